"""LISA (Garg et al., NeurIPS 2022): latent skills from a VQ codebook, a skill-conditioned CLIPort actor.

``model`` (selector, codebook, actor, checkpoints), ``data`` (demonstration steps), ``train``
(the trainer, ``TRAINER``), ``analysis`` (offline accuracy and code-usage report), ``agent``
(``LISAAgent``).  See docs/lisa.md.
"""
