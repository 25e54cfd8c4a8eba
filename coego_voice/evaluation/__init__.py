"""Prompt evaluation: labelled frame sets, the run over prompts x models, scores, reports
(see `coego eval-prompts --help`)."""
