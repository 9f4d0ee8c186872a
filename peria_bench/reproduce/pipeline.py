"""The pipeline: every command that makes the paper's checkpoints, runs and boards, declared once.

One function per method (``shared_parts``, ``cliport``, ``lisa``, ``par``, ``embodiedgpt``,
``susie``, ``cotdiffusion``, ``peria``, ``references``) declares its training and its evaluation
stages; ``peria-bench reproduce --dry-run`` prints them, and ``docs/reproduce.md`` quotes that
output (a test compares the two).  Budgets are the ones behind the committed checkpoints and
results (``checkpoints/**/config.json``, ``leaderboards/**/REPRODUCE.md``); ``--quick`` swaps in a
tiny budget (2 tasks, 4 demos each, 3 optimizer steps, test-sized networks where a trainer has
``--size tiny``, 1 seed x 1 episode) so that a whole data -> boards pass takes CPU-minutes.

Layout under ``--out ROOT``: ``data/<domain>``, ``checkpoints/<the committed names>`` (e.g.
``checkpoints/components/blocks_bowls/vision``, ``checkpoints/cliport/e2e``), ``runs/<domain>/<eval>``,
``boards/<domain>/``, ``ledger.json``.  Every stage runs with ``PERIA_CHECKPOINTS=ROOT/checkpoints``,
so a checkpoint named by another (the plan metrics' ``components/<domain>/vision``) is the
pipeline's own.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from peria_bench.reproduce.stages import GROUPS, BoardCheck, CollectCheck, RunCheck, Stage, TrainCheck

DOMAINS = ("blocks_bowls", "letters", "vima")
SEEDS5 = "0,1,2,3,4"


@dataclass(frozen=True)
class Options:
    """What ``peria-bench reproduce`` was asked for (see ``peria_bench.reproduce.add_arguments``)."""

    root: Path
    quick: bool = False
    domains: tuple[str, ...] = ("blocks_bowls",)
    workers: int | None = None  # None: each stage's committed value
    threads: int | None = None
    device: str = "cpu"


@dataclass(frozen=True)
class Domain:
    """The per-domain budget of the committed runs."""

    name: str
    demos: int  # oracle demonstrations per task (peria-bench collect --episodes)
    collect_workers: int
    cliport_steps: int
    cliport_eval_workers: int
    oracle: tuple[tuple[str, int, str], ...]  # (level, episodes, seeds) of the oracle's runs
    random_episodes: int
    quick_tasks: tuple[str, ...]
    #: the shared parts (tokenizer, vision encoder, LM, editor) are committed for this domain
    shared_parts: bool = False
    #: the learned planners with committed checkpoints in this domain (``PLANNERS``, by name)
    methods: tuple[str, ...] = ()
    #: the language actor the language planners get (``peria_agents.planner.DEFAULT_ACTORS``)
    language_actor: str = "language"
    #: language actors on the frozen shared encoder: (name, steps, options after ``--encoder``)
    shared_actors: tuple[tuple[str, int, tuple[Any, ...]], ...] = ()
    random_workers: int = 1
    goal_diff: bool = False  # the goal-diff reference (oracle subgoal images, no learned actor)
    #: the levels every planner is evaluated at (5 seeds; L1 as each method's stage says, the others x 1 episode)
    levels: tuple[str, ...] = ("L1",)


#: what Letters has committed so far (docs/components.md, "Letters"): the shared parts and these planners
LETTERS_SHARED = True
LETTERS_METHODS: tuple[str, ...] = ("lisa", "par", "embodiedgpt", "susie", "cotdiffusion", "peria")
#: the planners that read VIMA's multimodal prompts (pictures at their placeholders) and have VIMA checkpoints
VIMA_METHODS: tuple[str, ...] = ("lisa", "par", "embodiedgpt", "susie", "cotdiffusion", "peria")

DOMAIN_SPECS = {
    "blocks_bowls": Domain("blocks_bowls", 100, 2, 1200, 1, (("L1", 5, SEEDS5),), 5,
                           ("PutBlockInMatchingBowl", "MoveBlockinAreatoArea"), shared_parts=True,
                           methods=("lisa", "par", "embodiedgpt", "susie", "cotdiffusion", "peria"),
                           language_actor="language_objects",
                           shared_actors=(("language_shared", 2000, ("--rotate", 2)),
                                          ("language_roles", 4000, ("--rotate", 2, "--text-fusion", "xattn",
                                                                    "--role-split", "and place")),
                                          ("language_objects", 4000, ("--rotate", 2, "--text-fusion", "xattn",
                                                                      "--role-split", "and place",
                                                                      "--object-fields", "color,size"))),
                           random_workers=2, goal_diff=True, levels=("L1", "L2", "L3")),
    "letters": Domain("letters", 30, 2, 1000, 1, (("L2", 20, "1"),), 2,
                      ("SortCentralSymmBlockstoArea", "SortHorizontalSymmBlockstoArea"),
                      shared_parts=LETTERS_SHARED, methods=LETTERS_METHODS, language_actor="language_roles",
                      shared_actors=(("language_roles", 4000, ("--rotate", 2, "--text-fusion", "xattn",
                                                               "--role-split", "to the")),),
                      levels=("L1", "L2", "L3")),
    "vima": Domain("vima", 60, 2, 1200, 1, (("L1", 50, "1"), ("L2", 50, "1"), ("L3", 50, "1")), 2,
                   ("RearrangeObjtoGoal", "SweepNoExceedCons"), shared_parts=True, methods=VIMA_METHODS,
                   levels=("L1", "L2", "L3")),
}


class Builder:
    """Collects the stages of one domain; ``q(full, quick)`` picks the budget."""

    def __init__(self, opt: Options, dom: Domain) -> None:
        self.opt, self.dom = opt, dom
        self.stages: list[Stage] = []
        self.root = opt.root
        self.data = str(opt.root / "data" / dom.name)
        self.tasks = ",".join(dom.quick_tasks) if opt.quick else dom.name

    def q(self, full: Any, quick: Any) -> Any:
        return quick if self.opt.quick else full

    def ck(self, *parts: str) -> str:
        """A checkpoint folder under ROOT/checkpoints, by its committed name."""
        return str(self.root.joinpath("checkpoints", *parts))

    def shared(self, part: str) -> str:
        return self.ck("components", self.dom.name, part)

    def actor(self, variant: str) -> str:
        return self.ck("cliport", variant) if self.dom.name == "blocks_bowls" else self.ck("cliport", self.dom.name, variant)

    def _add(self, group: str, short: str, argv: list[str], out: str, check: Any, needs: tuple[str, ...]) -> Stage:
        name = f"{self.dom.name}/{short}"
        full_needs = tuple(n if "/" in n else f"{self.dom.name}/{n}" for n in needs)
        stage = Stage(name, group, tuple(str(a) for a in argv), Path(out), check, full_needs)
        self.stages.append(stage)
        return stage

    # ------------------------------------------------------------------ the three commands
    def collect(self) -> Stage:
        from peria_envs.registration import select

        demos = self.q(self.dom.demos, 4)
        argv = ["peria-bench", "collect", "--tasks", self.tasks, "--episodes", demos, "--level", "train",
                "--obs-mode", "rgbd", "--seed", 0, "--workers", self.opt.workers or self.q(self.dom.collect_workers, 1),
                "--out", self.data]
        check = CollectCheck(tuple(select(self.tasks)), demos, 0, "train", "rgbd")
        return self._add("data", "data", argv, self.data, check, ())

    def train(self, short: str, agent: str, out: str, options: list[Any], *, steps: int, batch: int, threads: int = 1,
              needs: tuple[str, ...] = (), group: str = "train", config: str = "config.json",
              state: str = "train_state/state.json", extra_steps: dict[str, int] | None = None,
              expect: dict[str, Any] | None = None, gpu: bool = True) -> Stage:
        """``peria-bench train --agent AGENT --data D --out OUT OPTIONS --steps --batch --seed 0 --threads``
        (``--device`` too where the trainer can use one: ``gpu``)."""
        argv = ["peria-bench", "train", "--agent", agent, "--data", self.data, "--out", out, *options]
        if steps:
            argv += ["--steps", steps, "--batch", batch]
        argv += ["--seed", 0, "--threads", self.opt.threads or self.q(threads, 1)]
        if self.opt.device != "cpu" and gpu:
            argv += ["--device", self.opt.device]
        argv.append("--quiet")
        if expect is None:
            expect = {"extras.training.steps": steps, "extras.training.batch": batch, "extras.training.seed": 0}
        expect = {**expect, **(extra_steps or {})}
        check = TrainCheck(expect, steps_keys=tuple(k for k in expect if k.endswith(".steps")), config=config,
                           state=state, state_expect={"seed": 0, "batch_size": batch, "data": str(Path(self.data).resolve())})
        return self._add(group, short, argv, out, check, ("data", *needs))

    def evaluate(self, short: str, agent: str, *, checkpoint: str | None = None, actor: str | None = None,
                 planner: str | None = None, level: str = "L1", episodes: int = 1, seeds: str = "0", workers: int = 1,
                 needs: tuple[str, ...] = ()) -> Stage:
        """``peria-bench run`` into ROOT/runs/<domain>/<short>."""
        from peria_envs.registration import select

        episodes, seeds = self.q(episodes, 1), self.q(seeds, "0")
        out = str(self.root / "runs" / self.dom.name / short)
        argv = ["peria-bench", "run", "--agent", agent]
        argv += ["--checkpoint", checkpoint] if checkpoint else []
        argv += ["--agent-arg", f"actor={actor}"] if actor else []
        argv += ["--planner", planner] if planner else []
        argv += ["--tasks", self.tasks, "--level", level, "--episodes", episodes, "--seeds", seeds,
                 "--workers", self.opt.workers or self.q(workers, 1), "--out", out, "--quiet"]
        expect = {"agent": agent, "agent_kwargs": {"actor": actor} if actor else {}, "checkpoint": checkpoint,
                  "env_ids": select(self.tasks), "episodes": episodes, "seeds": [int(s) for s in seeds.split(",")],
                  "level": level, "planner": planner}
        return self._add("eval", f"eval-{short}", argv, out, RunCheck(expect), needs)

    def planner_evals(self, short: str, agent: str, **kw: Any) -> None:
        """:meth:`evaluate` at L1 (``eval-SHORT``) and at the domain's other levels (``eval-SHORT-L2`` ...,
        one episode per seed)."""
        self.evaluate(short, agent, **kw)
        for level in self.dom.levels[1:]:
            self.evaluate(f"{short}-{level}", agent, **{**kw, "level": level, "episodes": 1})

    def board(self) -> Stage:
        evals = [s for s in self.stages if s.group == "eval"]
        inputs = [str(s.out / "results.json") for s in evals]
        label = (self.root / "boards" / self.dom.name).as_posix().rstrip("/") + "/"
        argv = ["peria-bench", "leaderboard", *inputs, "--out", label]
        check = BoardCheck("peria-bench leaderboard " + " ".join(inputs) + f" --out {label}", tuple(inputs))
        return self._add("board", "board", argv, label, check, tuple(s.name for s in evals))


# ---------------------------------------------------------------------- one function per method
def shared_parts(b: Builder) -> None:
    """docs/components.md: the tokenizer, vision encoder, language model and image editor (the recipe of
    the committed ``components/blocks_bowls/editor_cw``: text tower, residual scale 8, change weight 20)."""
    tok, vis = b.shared("tokenizer"), b.shared("vision")
    b.train("tokenizer", "tokenizer", tok, ["--vocab-size", 1000, "--img-tokens", 4], steps=0, batch=0, group="shared",
            expect={"component": "tokenizer", "img_tokens": 4, "max_len": 128}, gpu=False)
    b.train("vision", "vision-encoder", vis, ["--tokenizer", tok, "--save-every", b.q(50, 3), "--val-every", b.q(100, 3),
                                              *b.q([], ["--val-limit", 8])],
            steps=b.q(400, 3), batch=b.q(64, 8), threads=2, needs=("tokenizer",), group="shared")
    b.train("lm", "language-model", b.shared("lm"), ["--tokenizer", tok, "--save-every", b.q(100, 3),
                                                     "--val-every", b.q(200, 3), *b.q([], ["--val-limit", 4])],
            steps=b.q(800, 3), batch=b.q(32, 4), threads=2, needs=("tokenizer",), group="shared")
    b.train("editor", "image-editor", b.shared("editor"),
            ["--tokenizer", tok, "--encoder", vis, "--text-tower", vis, "--residual-scale", 8, "--change-weight", 20,
             "--save-every", b.q(200, 3), "--val-every", b.q(1000, 3),
             "--val-limit", b.q(16, 2), "--sample-steps", b.q(20, 2), *b.q([], ["--size", "tiny"])],
            steps=b.q(4000, 3), batch=b.q(16, 4), needs=("tokenizer", "vision"), group="shared")


CLIPORT_VARIANTS = (("e2e", None), ("language", "oracle-language"), ("goal", "oracle-image"), ("both", "oracle-both"))


def cliport(b: Builder) -> None:
    """docs/cliport.md, leaderboards/cliport/**/REPRODUCE.md: the four actors per domain (the planners'
    actors too) and the domain's actors on the shared frozen encoder (:attr:`Domain.shared_actors`)."""
    small = b.q([], ["--val-limit", 8])
    for name, planner in CLIPORT_VARIANTS:
        b.train(f"cliport-{name}", "cliport", b.actor(name),
                ["--variant", name, "--save-every", b.q(200, 3), "--val-every", b.q(200, 3), *small,
                 *b.q([], ["--size", "tiny"])],
                steps=b.q(b.dom.cliport_steps, 3), batch=b.q(8, 4))
        b.evaluate(f"cliport-{name}", "cliport", checkpoint=b.actor(name), planner=planner, episodes=2, seeds=SEEDS5,
                   workers=b.dom.cliport_eval_workers, needs=(f"cliport-{name}",))
    for name, steps, options in b.dom.shared_actors:  # the shared encoder fixes the actor's size: no --size tiny
        b.train(f"cliport-{name}", "cliport", b.actor(name),
                ["--variant", "language", "--backbone", "shared", "--encoder", b.shared("vision"), *options,
                 "--save-every", b.q(200, 3), "--val-every", b.q(500, 3), *small],
                steps=b.q(steps, 3), batch=b.q(8, 4), needs=("vision",))
        b.evaluate(f"cliport-{name}", "cliport", checkpoint=b.actor(name), planner="oracle-language", episodes=2,
                   seeds=SEEDS5, workers=b.dom.cliport_eval_workers, needs=(f"cliport-{name}",))


def lisa(b: Builder) -> None:
    """docs/lisa.md: skill selector + codebook + skill-conditioned actor; L1 (5 x 2), L2 and L3 (5 x 1)."""
    out = b.ck("lisa", b.dom.name)
    b.train("lisa", "lisa", out, ["--vision", b.shared("vision"),
                                  *b.q([], ["--init-batch", 8, "--save-every", 3, "--val-every", 3])],
            steps=b.q(1200, 3), batch=b.q(8, 4), needs=("vision",), gpu=False)  # its trainer runs on CPU only
    for level, episodes in (("L1", 2), ("L2", 1), ("L3", 1)):
        b.evaluate(f"lisa-{level}", "lisa", checkpoint=out, level=level, episodes=episodes, seeds=SEEDS5, needs=("lisa",))


def par(b: Builder) -> None:
    """docs/par.md: the reporter (captioner) and the text-only planner, each from the shared LM."""
    out = b.ck("par", b.dom.name)
    common = ["--lm", b.shared("lm"), "--vision", b.shared("vision"), "--reporter-steps", b.q(200, 3),
              "--save-every", b.q(50, 3), *b.q([], ["--val-every", 3, "--val-limit", 2, "--caption-val", 1])]
    for part in ("reporter", "planner"):
        steps = b.q(200 if part == "reporter" else 600, 3)
        b.train(f"par-{part}", "par", out, ["--part", part, *common], steps=b.q(600, 3), batch=b.q(16, 4),
                needs=("vision", "lm"), config=f"{part}/config.json", state=f"{part}/train_state/state.json",
                expect={"extras.training.steps": steps, "extras.training.batch": b.q(16, 4), "extras.training.seed": 0})
    act = b.dom.language_actor
    b.planner_evals("par", "par", checkpoint=out, actor=b.actor(act), seeds=SEEDS5,
                    needs=("par-reporter", "par-planner", f"cliport-{act}"))


def embodiedgpt(b: Builder) -> None:
    """docs/embodiedgpt.md: vision tokens through an embodied-former into the shared LM."""
    out = b.ck("embodiedgpt", b.dom.name)
    b.train("embodiedgpt", "embodiedgpt", out, ["--lm", b.shared("lm"), "--vision", b.shared("vision"),
                                                *b.q([], ["--save-every", 3, "--val-every", 3, "--val-limit", 2])],
            steps=b.q(600, 3), batch=b.q(16, 4), needs=("vision", "lm"))
    act = b.dom.language_actor
    b.planner_evals("embodiedgpt", "embodiedgpt", checkpoint=out, actor=b.actor(act), seeds=SEEDS5,
                    needs=("embodiedgpt", f"cliport-{act}"))


def susie(b: Builder) -> None:
    """docs/susie.md: the shared editor fine-tuned on (keyframe, sub-instruction, next keyframe); oracle steps."""
    out = b.ck("susie", b.dom.name)
    b.train("susie", "susie", out, ["--editor", b.shared("editor"), "--encoder", b.shared("vision"),
                                    "--val-every", b.q(300, 3), "--val-limit", b.q(16, 2), "--save-every", b.q(100, 3),
                                    *b.q([], ["--sample-steps", 2])],
            steps=b.q(600, 3), batch=b.q(16, 4), needs=("vision", "editor"))
    b.planner_evals("susie", "susie", checkpoint=out, actor=b.actor("goal"), planner="oracle-language", seeds=SEEDS5,
                    needs=("susie", "cliport-goal"))


def cotdiffusion(b: Builder) -> None:
    """docs/cotdiffusion.md: stage 1 (alignment) into OUT.stage1, then stage 2 (diffusion) into OUT."""
    out = b.ck("cotdiffusion", b.dom.name)
    quick = ["--align-steps", 3, "--align-batch", 8, "--backward-batch", 2, "--sample-steps", 2]
    b.train("cotdiffusion", "cotdiffusion", out,
            ["--editor", b.shared("editor"), "--vision", b.shared("vision"), "--encoder", b.shared("vision"),
             "--val-every", b.q(300, 3), "--val-limit", b.q(16, 2), "--save-every", b.q(100, 3), *b.q([], quick)],
            steps=b.q(600, 3), batch=b.q(16, 4), needs=("vision", "editor"),
            extra_steps={"extras.alignment_training.steps": b.q(300, 3)})
    b.planner_evals("cotdiffusion", "cotdiffusion", checkpoint=out, actor=b.actor("goal"), seeds=SEEDS5,
                    needs=("cotdiffusion", "cliport-goal"))


def peria(b: Builder) -> None:
    """docs/peria.md: perceive (captions + VQA), then reason + imagine; the ``both`` actor acts."""
    out = b.ck("peria", b.dom.name)
    b.train("peria", "peria", out,
            ["--lm", b.shared("lm"), "--vision", b.shared("vision"), "--editor", b.shared("editor"),
             "--perceive-steps", b.q(300, 3), *b.q([], ["--save-every", 3, "--val-every", 3, "--val-limit", 2])],
            steps=b.q(600, 3), batch=b.q(16, 4), needs=("vision", "lm", "editor"), state="stages/plan/train_state/state.json",
            extra_steps={"extras.perceive.steps": b.q(300, 3)})
    b.planner_evals("peria", "peria", checkpoint=out, actor=b.actor("both"), seeds=SEEDS5, needs=("peria", "cliport-both"))


def references(b: Builder) -> None:
    """results/leaderboard, results/oracle_*: the oracle (ceiling), random (floor), goal-diff (oracle images)."""
    for level, episodes, seeds in b.dom.oracle:
        name = "oracle" if len(b.dom.oracle) == 1 else f"oracle-{level}"
        b.evaluate(name, "oracle", level=level, episodes=episodes, seeds=seeds, workers=2)
    b.evaluate("random", "random", episodes=b.dom.random_episodes, seeds=SEEDS5, workers=b.dom.random_workers)
    if b.dom.goal_diff:
        b.evaluate("goal-diff", "goal-diff", planner="oracle-image", seeds=SEEDS5, workers=2)


PLANNERS = (lisa, par, embodiedgpt, susie, cotdiffusion, peria)


def build(opt: Options) -> list[Stage]:
    """Every stage for ``opt``, in the order data -> shared parts -> methods -> evaluations -> boards."""
    stages: list[Stage] = []
    for name in opt.domains:
        b = Builder(opt, DOMAIN_SPECS[name])
        b.collect()
        if b.dom.shared_parts:
            shared_parts(b)
        cliport(b)
        for method in PLANNERS:
            if method.__name__ in b.dom.methods:
                method(b)
        references(b)
        b.board()
        stages += b.stages
    order = {g: i for i, g in enumerate(GROUPS)}
    return sorted(stages, key=lambda s: order[s.group])  # stable: domains, then definition order, within a group
