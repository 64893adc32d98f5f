"""The racing agent: InceptionV1 features, supervised pretraining and Algorithm 1 (greedy
label-regularised actor-critic) on ``RegQRacing`` (v1 by default, v0 for the paper's
presets); ``greedy.train`` runs it end to end."""
