"""Evaluation: localization, sign-understanding and floor-plan extraction metrics, and the
truth graphs they score against. The runtime never imports this package."""
