"""Numerical checks of every claim of the FPO paper (Sections 3-4, Appendices A-B)."""
