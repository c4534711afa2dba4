"""Offline analyses of the flight stack: closed-loop stability of the conventional and proposed methods
(Appendices C and D of the paper)."""
