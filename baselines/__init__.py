"""Baseline methods (CLIPort, LISA, PAR, EmbodiedGPT, SuSIE, CoTDiffusion) behind the Agent interface."""
