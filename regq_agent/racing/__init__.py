"""The racing agent: InceptionV1 features, supervised pretraining and Algorithm 1 (greedy
label-regularised actor-critic) on ``RegQRacing-v0``; ``greedy.train`` runs it end to end."""
