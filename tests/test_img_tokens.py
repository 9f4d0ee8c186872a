"""More ``[IMG]`` tokens than the shared tokenizer has (PERIA's K = 8): the tokenizer grows by
appending specials, every old id stays, and the language model grows its embeddings to match."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from peria_agents.components.language_model import LanguageModel, LMConfig
from peria_agents.components.text_tokenizer import TextTokenizer

TOKENIZER = Path(__file__).parent.parent / "checkpoints" / "components" / "blocks_bowls" / "tokenizer"
TEXTS = ["pick up the small orange block and place it on the pink bowl <sep> [IMG0] [IMG3]", "Stack all the blocks."]


@pytest.fixture(scope="module")
def tok() -> TextTokenizer:
    return TextTokenizer.load(TOKENIZER)


def test_appended_img_tokens_keep_every_old_id(tok, tmp_path):
    big = tok.with_img_tokens(8)
    assert tok.n_img == 4 and big.n_img == 8 and len(big) == len(tok) + 4
    assert big.img_ids[:4] == tok.img_ids and big.img_ids[4:] == list(range(len(tok), len(tok) + 4))
    for t in TEXTS:
        assert big.encode(t) == tok.encode(t)
    assert big.encode("[IMG4][IMG7]", bos=False, eos=False) == [big.img_ids[4], big.img_ids[7]]
    assert big.extends(tok) and not tok.extends(big) and tok.extends(tok)
    assert big.fingerprint() != tok.fingerprint() and tok.with_img_tokens(4) is tok
    big.save(tmp_path)
    again = TextTokenizer.load(tmp_path)
    assert again.fingerprint() == big.fingerprint() and again.n_img == 8 and again.extends(tok)


def test_another_tokenizer_is_not_an_extension(tok):
    other = TextTokenizer.train(TEXTS * 3, vocab_size=300)
    assert not other.extends(tok) and not other.with_img_tokens(8).extends(tok)


def test_the_language_model_grows_its_embeddings_and_keeps_the_old_rows(tok, tmp_path):
    torch.manual_seed(0)
    lm = LanguageModel(LMConfig.tiny(len(tok)), tok)
    before = lm.lm.get_input_embeddings().weight.detach().clone()
    ids = torch.tensor([tok.encode(TEXTS[1])])
    logits_before = lm.lm(input_ids=ids).logits.detach()
    big = tok.with_img_tokens(8)
    lm.with_tokenizer(big)
    w = lm.lm.get_input_embeddings().weight
    assert w.shape[0] == len(big) == lm.cfg.vocab_size and torch.equal(w[: len(tok)], before)
    assert torch.allclose(w[len(tok):], before.mean(0).expand(4, -1))
    assert lm.lm.get_output_embeddings().weight.data_ptr() == w.data_ptr()  # still tied
    assert torch.allclose(lm.lm(input_ids=ids).logits[..., : len(tok)], logits_before, atol=1e-6)
    lm.save(tmp_path / "lm")
    back = LanguageModel.load(tmp_path / "lm")
    assert back.cfg.vocab_size == len(big) and back.tokenizer.n_img == 8
    with pytest.raises(ValueError, match="does not extend"):
        lm.with_tokenizer(TextTokenizer.train(TEXTS * 3, vocab_size=300))
