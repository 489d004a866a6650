"""System identification: ARX least squares (§3.2), output-error refinement (ERRATA 3),
recursive least squares (§4.3.1), PI weight fit (§2.2, Appendix A) and validation metrics."""
