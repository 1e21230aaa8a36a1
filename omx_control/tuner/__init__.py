"""GA gain tuning of seed 000 §IV.B (issue 8): batched closed-loop rollouts, the GA, the `omx_tuner` CLI."""
