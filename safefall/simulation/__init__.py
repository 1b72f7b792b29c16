"""What the simulator computes and what the task asks of it (dm_control's physics / task split).

* ``model``: the MJCF humanoid and its loader, named joint and body groups, readers (Table 4.1);
* ``actuation``: the exoskeleton's motors, torque-speed envelope, delay and noise;
* ``falls``: ``FallSpec``, the training sampler per direction (4.1.2), the nine test cases (4.2);
* ``reward``: the four terms of Eq. 4.4-4.7 (Table 2);
* ``impacts`` and ``injury``: first floor contacts, impact velocities, HIC15;
* ``env``: ``FallEnv``, the TorchRL ``EnvBase`` that joins them;
* ``transforms``: what the thesis layers on top (the 30 Hz action filter, input noise);
* ``probe``: the inputs' max |value| from random actions (the scale of Eq. 4.2 and Appendix A).
"""
