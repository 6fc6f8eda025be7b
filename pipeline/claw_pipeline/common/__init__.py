"""What several claw_pipeline commands share: the stage runner and its checks, statistics, report
helpers, the latent spaces and lookup table of the planning benchmarks, and the Rerun helpers.
No command imports another command's modules; what two of them need lives here."""
