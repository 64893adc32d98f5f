"""Experiments and reporting: the shared trial runner, the racing alpha sweep and ablation, the
MuJoCo Fig. 6 comparison, and their plots."""
