"""Learning: Gymnasium, PettingZoo and vector environments, the thesis DQN, imitation, training.

Importing the package registers the Gymnasium id `Foosball-v0` (foosball_learning.registration).
"""

from foosball_learning.registration import register as _register

_register()
