"""Soft Actor-Critic on the fall task (chapter 3, Table 1).

* ``agent``: actor, critics, the input-scaled initialisation (Eq. 4.2), TorchRL's ``SACLoss``;
* ``fused_sac``: the same objectives as one fused loss module (``agent.loss=fused``);
* ``manual_sac``: the fused loss with its gradients written by hand, no autograd (``agent.loss=manual``);
* ``replay``: the Eq. 4.1 reward-rewriting writer and the replay buffer;
* ``demos``: oracle demonstrations replayed into a second buffer and mixed into minibatches (``train.demos``);
* ``factory``: ``make_environment`` / ``make_collector`` and the Gymnasium-task env;
* ``train``: the training loop (validation, checkpoints, resume);
* ``logger``: W&B, offline by default.
"""
