"""Small models shared by the baselines, trained by the project on its own data.

There is no internet access to model hubs here, so the CPU-scale baselines do not use CLIP or a
pretrained language model by default: a word-level tokenizer is built from the dataset's texts
(:mod:`baselines.common.tokenizer`), and a small transformer text encoder and a small ResNet image
encoder (:mod:`baselines.common.encoders`) are trained on the demonstrations.  Every later agent
(PAR, SuSIE, PERIA's actor) can reuse them so that comparisons are about planning, not backbones.
"""

from baselines.common.camera import TopCamera
from baselines.common.encoders import ImageEncoder, TextEncoder, TextEncoderConfig
from baselines.common.tokenizer import WordTokenizer

__all__ = ["ImageEncoder", "TextEncoder", "TextEncoderConfig", "TopCamera", "WordTokenizer"]
