"""Pieces shared by the continuous-time algorithms."""
