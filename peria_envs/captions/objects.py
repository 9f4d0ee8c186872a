"""How captions name an object: its noun, attributes, areas, and the fewest words that single it out."""

from __future__ import annotations

from typing import Any

from peria_envs import workspace
from peria_envs.captions.words import plural

Ann = dict[str, Any]
Obj = dict[str, Any]

#: Kinds that never move on their own and cannot be grasped (kinematic bowls, flat zones).
FIXTURE_KINDS = ("bowl", "zone", "base")
#: Order in which object types are listed; other types follow in order of appearance.
KIND_ORDER = ("block", "bowl", "zone", "letter")


def is_vima(obj: Obj) -> bool:
    """A VIMA-BENCH object record (``VimaEnv.put``: shape, texture and role attributes).

    VIMA objects are named by texture and shape ("the polka dot heart"), as the VIMA oracle names
    them; their ``color`` is only the texture's dominant color.
    """
    return bool(obj.get("role")) and bool(obj.get("texture")) and bool(obj.get("shape"))


def shape_display(shape: str) -> str:
    """'heart', 'L-shaped block', 'letter A': the VIMA display name of a shape."""
    try:
        from peria_envs.vima import shapes

        return shapes.spec(shape).display
    except (ImportError, ValueError):
        return str(shape).replace("_", " ")


def noun(obj: Obj) -> str:
    """The object's noun: 'block', 'bowl', 'letter N', 'star' (a VIMA ``shape``)."""
    if obj.get("letter"):
        return f"letter {obj['letter']}"
    if obj.get("shape"):
        return shape_display(str(obj["shape"]))
    return str(obj["kind"])


def type_noun(obj: Obj) -> str:
    """The object's type for counting types: 'block', 'bowl', 'letter', 'star'."""
    if obj.get("letter") or obj.get("kind") == "letter":
        return "letter"
    if obj.get("shape"):
        return shape_display(str(obj["shape"]))
    return str(obj["kind"])


def texture_suffix(obj: Obj) -> str:
    tex = obj.get("texture")
    if is_vima(obj):
        return ""  # the texture leads the phrase instead
    if not tex or tex == obj.get("color"):
        return ""
    tex = str(tex).replace("_", " ")
    return f" {tex}" if tex.startswith("with ") else f" with {tex}"


def phrase(obj: Obj, size: bool = True, n: int = 1) -> str:
    """Full attribute noun phrase without article: 'small red block', 'red stars with stripes'."""
    words = []
    if size and obj.get("size"):
        words.append(str(obj["size"]))
    if is_vima(obj):
        words.append(str(obj["texture"]))
    elif obj.get("color"):
        words.append(str(obj["color"]))
    words.append(plural(noun(obj), n))
    return " ".join(words) + texture_suffix(obj)


def is_movable(obj: Obj) -> bool:
    return obj.get("kind") not in FIXTURE_KINDS


def areas_of(obj: Obj) -> list[str]:
    """Named areas holding the object's footprint centre (recomputed when the key is missing)."""
    if "areas" in obj:
        return list(obj["areas"])
    x, y = obj["position"][:2]
    return workspace.areas_containing(float(x), float(y))


def quadrant(obj: Obj) -> str | None:
    """The first quadrant containing the object, as ``language._quadrant`` picks it."""
    areas = areas_of(obj)
    return next((q for q in workspace.QUADRANTS if q in areas), None)


def corner(obj: Obj) -> str | None:
    areas = areas_of(obj)
    return next((c for c in workspace.CORNERS if c in areas), None)


def _type_key(obj: Obj) -> tuple:
    return (obj.get("kind"), noun(obj), obj.get("texture"))


def name(obj: Obj, objects: list[Obj]) -> str:
    """'the red block', 'the small red block', 'the small red block in the top left area'.

    The same rule as ``language.describe`` (which the oracle's sub-instructions use): color, then
    size when the color is shared, then the quadrant when it singles the object out.
    """
    peers = [o for o in objects if _type_key(o) == _type_key(obj) and o.get("color") == obj.get("color")]
    words = [str(obj["color"])] if obj.get("color") else []
    if is_vima(obj):  # "the polka dot heart" (texture and shape, as the VIMA oracle says)
        words = [str(obj["texture"])]
    if len(peers) > 1 and obj.get("size"):
        words.insert(0, str(obj["size"]))
        peers = [o for o in peers if o.get("size") == obj.get("size")]
    text = "the " + " ".join([*words, noun(obj)]) + texture_suffix(obj)
    if len(peers) > 1:
        quad = quadrant(obj)
        if quad is not None and sum(1 for o in peers if quadrant(o) == quad) == 1:
            text += f" in the {quad}"
    return text


def by_id(ann: Ann) -> dict[str, Obj]:
    return {o["id"]: o for o in ann.get("objects", [])}


def objects_of_type(ann: Ann, type_name: str) -> list[Obj]:
    return [o for o in ann.get("objects", []) if type_noun(o) == type_name]


def types_in_order(objects: list[Obj]) -> list[str]:
    """Distinct object types: blocks, bowls, zones, letters first, then others as they appear."""
    seen = list(dict.fromkeys(type_noun(o) for o in objects))
    return [k for k in KIND_ORDER if k in seen] + [k for k in seen if k not in KIND_ORDER]
