"""The full-scale loaders on tiny randomly initialised models of the real classes, saved to tmp_path."""

from __future__ import annotations

import pytest
import torch

from peria_agents.components import pretrained
from peria_agents.components.text_tokenizer import TextTokenizer

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def hf_tok():
    texts = ["pick up the red block and place it in the blue bowl", "make the block red", "a photo of a table"] * 3
    return TextTokenizer.train(texts, vocab_size=300, max_len=16).to_hf()


def test_clip_loads_from_a_local_folder(tmp_path, hf_tok):
    from transformers import CLIPConfig, CLIPModel

    torch.manual_seed(0)
    cfg = CLIPConfig(text_config=dict(vocab_size=len(hf_tok), hidden_size=32, intermediate_size=37, num_hidden_layers=1,
                                      num_attention_heads=2, max_position_embeddings=16, bos_token_id=1, eos_token_id=2,
                                      pad_token_id=0),
                     vision_config=dict(hidden_size=32, intermediate_size=37, num_hidden_layers=1, num_attention_heads=2,
                                        image_size=32, patch_size=8),
                     projection_dim=16)
    CLIPModel(cfg).save_pretrained(tmp_path)
    hf_tok.save_pretrained(tmp_path)
    model, tok = pretrained.load_clip(tmp_path, device="cpu")
    ids = tok(["make the block red"], return_tensors="pt", padding="max_length", max_length=16)
    with torch.no_grad():
        out = model(input_ids=ids["input_ids"], attention_mask=ids["attention_mask"], pixel_values=torch.zeros(1, 3, 32, 32))
    assert out.image_embeds.shape == (1, 16) and out.text_embeds.shape == (1, 16)


def test_causal_lm_loads_and_generates(tmp_path, hf_tok):
    from transformers import GPT2Config, GPT2LMHeadModel

    torch.manual_seed(0)
    GPT2LMHeadModel(GPT2Config(vocab_size=len(hf_tok), n_layer=1, n_embd=32, n_head=2, n_positions=32)).save_pretrained(tmp_path)
    hf_tok.save_pretrained(tmp_path)
    model, tok = pretrained.load_causal_lm(tmp_path, device="cpu")
    ids = tok("pick up the", return_tensors="pt")["input_ids"]
    out = model.generate(ids, max_new_tokens=3, do_sample=False, pad_token_id=0)
    assert out.shape == (1, ids.shape[1] + 3)


def test_instruct_pix2pix_pipeline_loads_and_edits(tmp_path, hf_tok):
    from diffusers import AutoencoderKL, DDIMScheduler, StableDiffusionInstructPix2PixPipeline, UNet2DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel

    torch.manual_seed(0)
    unet = UNet2DConditionModel(sample_size=8, in_channels=8, out_channels=4, layers_per_block=1,
                                block_out_channels=(16, 32), down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"),
                                up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"), cross_attention_dim=32,
                                attention_head_dim=8, norm_num_groups=8)
    vae = AutoencoderKL(in_channels=3, out_channels=3, down_block_types=("DownEncoderBlock2D", "DownEncoderBlock2D"),
                        up_block_types=("UpDecoderBlock2D", "UpDecoderBlock2D"), block_out_channels=(8, 16),
                        latent_channels=4, norm_num_groups=8, sample_size=16)
    text = CLIPTextModel(CLIPTextConfig(vocab_size=len(hf_tok), hidden_size=32, intermediate_size=37, num_hidden_layers=1,
                                        num_attention_heads=2, max_position_embeddings=16, bos_token_id=1, eos_token_id=2,
                                        pad_token_id=0))
    pipe = StableDiffusionInstructPix2PixPipeline(vae=vae, text_encoder=text, tokenizer=hf_tok, unet=unet,
                                                  scheduler=DDIMScheduler(), safety_checker=None, feature_extractor=None,
                                                  requires_safety_checker=False)
    pipe.save_pretrained(tmp_path)
    loaded = pretrained.load_instruct_pix2pix(tmp_path, device="cpu")
    image = torch.rand(1, 3, 16, 16)
    out = loaded("make the block red", image=image, num_inference_steps=2, guidance_scale=7.5, image_guidance_scale=1.5,
                 output_type="pt", generator=torch.Generator().manual_seed(0)).images
    assert out.shape == (1, 3, 16, 16)


def test_missing_files_name_what_is_missing(tmp_path):
    with pytest.raises(pretrained.MissingWeights, match="no folder"):
        pretrained.load_clip(tmp_path / "nope")
    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(pretrained.MissingWeights, match="missing model.safetensors or"):
        pretrained.load_causal_lm(tmp_path)
    with pytest.raises(pretrained.MissingWeights, match="missing model_index.json, unet, vae, text_encoder, tokenizer, scheduler"):
        pretrained.load_instruct_pix2pix(tmp_path)
    with pytest.raises(ValueError, match="no CUDA device"):
        pretrained.load_clip(tmp_path, device="cuda") if not torch.cuda.is_available() else pytest.skip("CUDA present")
