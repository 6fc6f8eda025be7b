"""Table 7 of `claw-paper-eval`: controllability (PSNR and ΔPSNR)."""
