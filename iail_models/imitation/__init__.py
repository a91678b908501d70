"""Imitation by intention: candidate scoring (Eqs. 6-7), selection (Eqs. 8-10), team allocation (Eq. 11)."""
