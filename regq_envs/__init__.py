"""regq_envs: Gymnasium environments that hand the agent a reference actor's action in ``info``.

``import regq_envs`` registers ``RegQRacing-v0`` (and the labelled MuJoCo ids).
"""

from regq_envs.registration import register_all

register_all()

__all__ = ["register_all"]
