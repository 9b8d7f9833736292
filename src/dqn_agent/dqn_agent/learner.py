"""
The learning side of the DQN: learning network, target network, optimizer and one update.

One ``Learner.update()`` is SB3's DQN step: sample a minibatch, compute (Double) DQN n-step
targets with the target network, take one Adam step on the Huber or squared TD loss, copy the
target network when due. With prioritized replay the loss is weighted by the batch's
importance-sampling weights, and its TD errors go back to the replay as priorities. How the
networks compute (dtype, layout, first layer) is the learner's ``numerics``
(``dqn_agent.numerics``); what they compute is the same.
"""

from dataclasses import dataclass
import math
import threading

import numpy as np
import torch
from torch.nn import functional

from .config import DqnConfig
from .network import QNetwork
from .numerics import Numerics
from .replay import Batch, ReplayBuffer


@dataclass
class AgentStats:
    """Latest learning figures: loss and mean Q of the last update, and update count."""

    last_loss: float = math.nan
    mean_q: float = math.nan
    updates: int = 0


class Learner:
    """The learning network, its target network, the optimizer and one DQN update."""

    def __init__(self, config: DqnConfig, net: QNetwork, replay: ReplayBuffer,
                 replay_lock: threading.Lock, mirror_map: np.ndarray | None,
                 device: torch.device, numerics: Numerics | None = None) -> None:
        self.config = config
        self.numerics = numerics or net.numerics
        self.net = net.set_numerics(self.numerics)
        self.target = QNetwork(net.in_channels, net.n_actions, net.size).to(device)
        self.target.set_numerics(self.numerics)
        self.target.load_state_dict(net.state_dict())
        self.target.requires_grad_(False)
        # One fused kernel per parameter: the per-operation loop cost ~15% of an update on CPU.
        self.optimizer = torch.optim.Adam(net.parameters(), lr=config.learning_rate,
                                          eps=config.adam_eps, fused=True)
        self.replay = replay
        self.replay_lock = replay_lock
        self.mirror_map = mirror_map
        self.mirror_rng = np.random.default_rng([config.seed, 2])
        self.device = device
        self.stats = AgentStats()

    def _tensors(self, batch: Batch) -> tuple[torch.Tensor, ...]:
        states, next_states, actions = batch.states, batch.next_states, batch.actions
        if self.mirror_map is not None:
            # In place on the batch's own copies, only the chosen rows (a masked torch.where
            # over the whole batch cost 5% of an update).
            flip = self.mirror_rng.random(len(actions)) < 0.5
            states[flip] = states[flip, ..., ::-1]
            next_states[flip] = next_states[flip, ..., ::-1]
            actions = np.where(flip, self.mirror_map[actions], actions)
        return tuple(torch.from_numpy(array).to(self.device) for array in (
            states, actions, batch.returns, next_states, batch.discounts))

    def update(self) -> None:
        """Sample a minibatch, take one Adam step, copy the target network when due."""
        # Adam's moment estimates of weights that get no gradient (dead ReLU units) decay
        # through the subnormal range, where x86 arithmetic is many times slower: 15% of the
        # optimizer state after 14k training steps, one update 22 instead of 19 ms. Flushed to
        # zero in the thread that runs the update (they are far below Adam's eps anyway).
        torch.set_flush_denormal(True)
        with self.replay_lock:
            batch = self.replay.sample(self.config.batch_size, self._importance_exponent())
        states, actions, returns, next_states, discounts = self._tensors(batch)
        with self.numerics.autocast(self.device):
            q_values = self.net(states).gather(1, actions[:, None]).squeeze(1).float()
            with torch.no_grad():
                next_target_q = self.target(next_states).float()
                if self.config.double_dqn:
                    next_actions = self.net(next_states).argmax(dim=1, keepdim=True)
                    next_q = next_target_q.gather(1, next_actions).squeeze(1)
                else:
                    next_q = next_target_q.max(dim=1).values
                td_target = returns + discounts * next_q
        if self.config.loss == 'huber':
            losses = functional.smooth_l1_loss(q_values, td_target, reduction='none')
        else:
            losses = 0.5 * functional.mse_loss(q_values, td_target, reduction='none')
        if batch.weights is None:
            loss = losses.mean()
        else:
            loss = (torch.from_numpy(batch.weights).to(self.device) * losses).mean()
            with self.replay_lock:
                self.replay.update_priorities(
                    batch, (td_target - q_values).detach().cpu().numpy())
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        updates = self.stats.updates + 1
        if updates % self.config.target_update_interval == 0:
            self.target.load_state_dict(self.net.state_dict())
        self.stats = AgentStats(float(loss.detach()), float(q_values.detach().mean()), updates)

    def _importance_exponent(self) -> float:
        """Return prioritized replay's beta: beta0 at step 0, 1 from total_steps on."""
        beta0 = self.config.prioritized_replay_beta0
        done = self.stats.updates * self.config.train_frequency / self.config.total_steps
        return beta0 + (1.0 - beta0) * min(1.0, done)

    def state_dict(self) -> dict:
        """Return the learning side of a checkpoint: both networks, optimizer, counters."""
        return {'online': self.net.state_dict(), 'target': self.target.state_dict(),
                'optimizer': self.optimizer.state_dict(), 'updates': self.stats.updates,
                'mirror': self.mirror_rng.bit_generator.state}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.net.load_state_dict(state['online'])
        self.target.load_state_dict(state['target'])
        self.optimizer.load_state_dict(state['optimizer'])
        self.stats = AgentStats(updates=int(state['updates']))
        self.mirror_rng.bit_generator.state = state['mirror']
