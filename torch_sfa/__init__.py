"""torch_sfa: Slow Feature Analysis as fit/forward PyTorch modules."""
