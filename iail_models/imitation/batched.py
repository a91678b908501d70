"""Many robots' generators and motion encoders evaluated as one batched matmul per layer.

Robots whose networks have the same hidden layers are stacked into (R, out, in) weight tensors once; a step then
costs one `baddbmm` per layer for the whole group instead of one small matmul per robot. Robots of different bodies
(other state, action or horizon sizes) join one group by zero-padding: a padded input column meets a zero weight
column and a padded output row is a zero weight row, so every robot's numbers are exactly its own model's. Padding
costs FLOPs, so it is used while a step is small (a few learners x a few hundred candidates, where per-op overhead
dominates: one group instead of one per body); large fleets and large K keep one exact-shape group per body.
torch.func.vmap over stacked module states would also work, but it re-traces per call and does not batch the
normalisation buffers, so the plain stacked form is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from iail_models.generator import KERNEL_SHARPNESS
from iail_models.motion_encoder import rollout_block

# Up to this many candidate rows per step (robots x K), bodies of different sizes share one padded group: measured
# on the bench, 4 learners x 256 went 8.0 -> 6.0 ms padded, while 4 x 1,024 went 17 -> 23 ms (compute-bound).
MERGE_ROWS = 2048


def merge_bodies(robots: int, candidates: int) -> bool:
    return robots * candidates <= MERGE_ROWS


def _linears(net: nn.Sequential) -> list[nn.Linear]:
    layers = [m for m in net if isinstance(m, nn.Linear)]
    if [type(m) for m in net if not isinstance(m, nn.Linear)] != [nn.SiLU] * (len(layers) - 1):
        raise ValueError("batched evaluation supports Linear/SiLU stacks only")
    return layers


@dataclass
class _StackedMLP:
    weights: list[torch.Tensor]  # each (R, out, in)
    biases: list[torch.Tensor]  # each (R, 1, out)

    @classmethod
    def from_modules(
        cls, nets: list[nn.Sequential], in_columns: list[torch.Tensor], in_width: int, out_width: int
    ) -> _StackedMLP:
        """`in_columns[r]` says where robot r's first-layer inputs sit in the padded input of width `in_width`;
        outputs are padded to `out_width` rows."""
        layers = [_linears(net) for net in nets]
        depth = len(layers[0])
        weights, biases = [], []
        for i in range(depth):
            w0 = layers[0][i].weight
            rows = out_width if i == depth - 1 else w0.shape[0]
            cols = in_width if i == 0 else w0.shape[1]
            w = torch.zeros(len(nets), rows, cols)
            b = torch.zeros(len(nets), 1, rows)
            for r, ls in enumerate(layers):
                lw, lb = ls[i].weight.detach(), ls[i].bias.detach()
                if i == 0:
                    w[r, : lw.shape[0]][:, in_columns[r]] = lw
                else:
                    w[r, : lw.shape[0], : lw.shape[1]] = lw
                b[r, 0, : lb.shape[0]] = lb
            weights.append(w)
            biases.append(b)
        return cls(weights, biases)

    def rest(self, first: torch.Tensor) -> torch.Tensor:
        """The layers after the first, given the first layer's pre-activation output (R, K, hidden)."""
        if len(self.weights) == 1:
            return first
        return _StackedMLP(self.weights[1:], self.biases[1:])(F.silu(first, inplace=True))

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """x (R, K, in) -> (R, K, out), SiLU between layers as in `iail_models.nets.mlp`."""
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b, x, w.transpose(1, 2))
            if i < last:
                x = F.silu(x, inplace=True)  # a fresh buffer from baddbmm: no second allocation
        return x


def _per_step(stat: torch.Tensor, horizon: int) -> torch.Tensor:
    """(H * A,): action stats given per step (H, A) flattened, or per dimension (A,) repeated over the steps."""
    return stat.reshape(-1) if stat.ndim == 2 else stat.repeat(horizon)


def _padded(vectors: list[torch.Tensor], width: int, fill: float) -> torch.Tensor:
    """(R, 1, width): each robot's vector, padded with `fill`."""
    out = torch.full((len(vectors), 1, width), fill)
    for r, v in enumerate(vectors):
        out[r, 0, : v.numel()] = v.detach().reshape(-1)
    return out


@dataclass
class _StackedPrior:
    """Every robot's prior over z for the whole group at once: N(0, I), or its exemplar mixture (the same maths as
    `Generator.latents`, with each robot's stored exemplars zero-padded to the group's widest and largest)."""

    exemplar: torch.Tensor  # (R,) bool: this robot samples from its exemplars
    state_mean: torch.Tensor  # (R, 1, state_width)
    state_std: torch.Tensor
    states_t: torch.Tensor  # (R, state_width, E) normalised start states, transposed for one bmm
    sq_norms: torch.Tensor  # (R, 1, E), +inf where robot r has fewer than E exemplars
    mu_sd: torch.Tensor  # (R * E, 2 Z): posterior means and standard deviations, flat for one index_select
    neighbours: torch.Tensor  # (R, 1): the bandwidth's k, at most the robot's exemplar count
    # (R, 1, state_width): 1 on the columns robot r's kernel measures (`GeneratorConfig.kernel_columns`), else 0; the
    # exemplar states are stored with the others zeroed, so the distance is over those columns alone.
    kernel_mask: torch.Tensor

    @classmethod
    def from_generators(cls, generators: list[nn.Module], state_width: int) -> _StackedPrior:
        r, zd = len(generators), generators[0].config.latent_dim
        e = max(g.config.exemplars if g.config.prior == "exemplar" else 0 for g in generators)
        states, mu, sd = torch.zeros(r, e, state_width), torch.zeros(r, e, zd), torch.ones(r, e, zd)
        sq = torch.full((r, 1, e), float("inf"))
        exemplar, k = torch.zeros(r, dtype=torch.bool), torch.ones(r, 1, dtype=torch.long)
        mask = torch.zeros(r, 1, state_width)
        for i, g in enumerate(generators):
            if g.config.prior != "exemplar":
                continue
            n, s = g.exemplar_states.shape
            c = g.config.kernel_columns or s
            mask[i, 0, :c] = 1.0
            states[i, :n, :c], mu[i, :n], sd[i, :n] = g.exemplar_states[:, :c], g.exemplar_mu, g.exemplar_sd
            sq[i, 0, :n] = g.exemplar_states[:, :c].square().sum(1)
            exemplar[i], k[i, 0] = True, min(g.config.neighbours, n)
        return cls(
            exemplar,
            _padded([g.state_mean for g in generators], state_width, 0.0),
            _padded([g.state_std for g in generators], state_width, 1.0),
            states.transpose(1, 2).contiguous(),
            sq,
            torch.cat([mu, sd], dim=2).reshape(r * e, 2 * zd),
            k,
            mask,
        )

    def latents(self, states: torch.Tensor, k: int, rng: torch.Generator) -> torch.Tensor:
        """states (R, state_width) in dataset units -> z (R, K, Z)."""
        r, zd = states.shape[0], self.mu_sd.shape[1] // 2
        eps = torch.randn(r, k, zd, generator=rng)
        if not bool(self.exemplar.any()):
            return eps
        s_n = (states[:, None] - self.state_mean) / self.state_std * self.kernel_mask  # (R, 1, S)
        # |s - e|^2 = |e|^2 - 2 s.e + |s|^2 as one batched matmul (no (R, E, S) difference tensor for 1,000 robots).
        d2 = torch.baddbmm(self.sq_norms, s_n, self.states_t, alpha=-2)[:, 0] + s_n[:, 0].square().sum(1, True)
        d2 = d2.clamp_min_(0.0)  # (R, E); +inf on padding
        kmax = int(self.neighbours.max())
        h2 = d2.topk(kmax, dim=1, largest=False).values.gather(1, self.neighbours - 1).clamp_min_(1e-6)
        weights = torch.softmax(d2.div_(h2).mul_(-KERNEL_SHARPNESS), dim=1)
        mixed = not bool(self.exemplar.all())
        if mixed:  # N(0, I) robots' rows (all +inf, NaN weights) are drawn from but not used
            weights = torch.where(self.exemplar[:, None], weights, torch.ones_like(weights))
        pick = torch.multinomial(weights, k, replacement=True, generator=rng)  # (R, K)
        e = d2.shape[1]
        rows = self.mu_sd.index_select(0, (pick + torch.arange(r)[:, None] * e).reshape(-1))
        mixture = torch.addcmul(rows[:, :zd], rows[:, zd:], eps.reshape(-1, zd)).reshape(r, k, zd)
        return torch.where(self.exemplar[:, None, None], mixture, eps) if mixed else mixture


class BatchedGroup:
    """One group of robots whose hidden layers agree: sample, then encode, for all of them at once.

    States go in padded to `state_width`; actions come out flat, padded to `action_width` (H * A of the widest
    robot); `actions_of(i, flat)` gives robot i's own (K, H, A).
    """

    def __init__(self, robots: list[str], generators: list[nn.Module], encoders: list[nn.Module]):
        self.robots = robots
        self.latent_dim = generators[0].config.latent_dim
        self.shapes = [(g.config.state_dim, g.config.horizon, g.config.action_dim) for g in generators]
        self.state_width = max(s for s, _, _ in self.shapes)
        self.action_width = max(h * a for _, h, a in self.shapes)
        sw, aw, zd = self.state_width, self.action_width, self.latent_dim

        # A first layer's padded input starts with the state's features [s | sin s | cos s] (3 x state_width); a
        # robot's weights on sin and cos sit in its angle columns (`iail_models.angle_features`), zeros elsewhere.
        def state_columns(s: int, angles: tuple[int, ...]) -> torch.Tensor:
            picked = torch.tensor(angles, dtype=torch.long)
            return torch.cat([torch.arange(s), sw + picked, 2 * sw + picked])

        fw = 3 * sw
        # Item-selecting decoders (`iail_models.item_selection`) also read the slot their z chose: a block of the
        # widest selector's width between the state features and z, zero weights for robots without one.
        self.selectors = [g.selector for g in generators]
        self._selector_norms = [(g.state_mean, g.state_std) for g in generators]
        self.selected_width = max((sel.width for sel in self.selectors if sel is not None), default=0)
        zw = fw + self.selected_width  # where z starts

        def chosen_columns(g: nn.Module) -> torch.Tensor:
            return fw + torch.arange(g.selector.width if g.selector is not None else 0)

        dec_cols = [
            torch.cat([state_columns(s, g.config.angles), chosen_columns(g), zw + torch.arange(zd)])
            for g, (s, _, _) in zip(generators, self.shapes, strict=True)
        ]  # [state features | chosen slot | z]
        # [state features | flat actions | rollout features]: the last block only for encoders with a dynamics model.
        self.dynamics = [e.dynamics for e in encoders]
        self.encoder_configs = [e.config for e in encoders]
        self.rollout_widths = [e.config.rollout_dim for e in encoders]
        self._stacked_dynamics: _StackedDynamics | None = None  # built on the first rollout
        rw = max(self.rollout_widths)
        enc_cols = [
            torch.cat([state_columns(s, e.config.angles), fw + torch.arange(h * a), fw + aw + torch.arange(r)])
            for e, (s, h, a), r in zip(encoders, self.shapes, self.rollout_widths, strict=True)
        ]
        self.decoder = _StackedMLP.from_modules([g.decoder for g in generators], dec_cols, zw + zd, aw)
        # Encoders that read which item a motion goes for (`iail_models.item_reading`) are not one MLP: each encodes
        # its own robot's candidates (one batch per robot), and the stacked encoder is not built.
        self.own_encoders = encoders if any(getattr(e, "reader", None) is not None for e in encoders) else None
        if self.own_encoders is None:
            embed = _linears(encoders[0].net)[-1].weight.shape[0]
            self.encoder = _StackedMLP.from_modules([e.net for e in encoders], enc_cols, fw + aw + rw, embed)

        def tiled(models, name: str) -> list[torch.Tensor]:  # action stats per step, flat over the horizon
            return [_per_step(getattr(m, name).detach(), h) for m, (_, h, _) in zip(models, self.shapes, strict=True)]

        def pair(models, mean: str, std: str, width: int, per_step: bool = False):
            means = tiled(models, mean) if per_step else [getattr(m, mean) for m in models]
            stds = tiled(models, std) if per_step else [getattr(m, std) for m in models]
            return _padded(means, width, 0.0), _padded(stds, width, 1.0)

        def state_pair(models):  # sin and cos enter unnormalised
            mean, std = pair(models, "state_mean", "state_std", sw)
            return F.pad(mean, (0, 2 * sw)), F.pad(std, (0, 2 * sw), value=1.0)

        g_state = state_pair(generators)
        g_action = pair(generators, "action_mean", "action_std", aw, per_step=True)
        e_state = state_pair(encoders)
        e_action = pair(encoders, "action_mean", "action_std", aw, per_step=True)
        if rw:  # rollout features come normalised already
            e_action = (F.pad(e_action[0], (0, rw)), F.pad(e_action[1], (0, rw), value=1.0))
        # The normalisations are folded into the weights (x_n = (x - m) / sd meets W: W / sd and b - W m / sd; the
        # decoder's un-normalising output a = out * sd + m scales its last rows), and the state's share of each
        # first layer is computed once per robot rather than once per candidate: a step is then matmuls and SiLUs.
        _fold_output(self.decoder, *g_action)
        self.dec_state, self.dec_rest_input = _split_first_layer(self.decoder, fw, g_state)
        if self.own_encoders is None:
            self.enc_state, self.enc_rest_input = _split_first_layer(self.encoder, fw, e_state, e_action)
        self.prior = _StackedPrior.from_generators(generators, sw)

    def latents(self, states: torch.Tensor, k: int, rng: torch.Generator) -> torch.Tensor:
        """K draws of z per robot from its own generator's prior: states (R, state_width) -> (R, K, Z)."""
        return self.prior.latents(states, k, rng)

    def stack_states(self, states: list[torch.Tensor]) -> torch.Tensor:
        """(R, state_width): each robot's state vector, zero-padded."""
        return _padded(states, self.state_width, 0.0).squeeze(1)

    def actions_of(self, i: int, flat: torch.Tensor) -> torch.Tensor:
        """Robot i's (K, H, A) from the group's flat padded (R, K, action_width) actions."""
        _, h, a = self.shapes[i]
        return flat[i, :, : h * a].reshape(flat.shape[1], h, a)

    @torch.no_grad()
    def sample(self, states: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """states (R, state_width), z (R, K, Z) from the prior -> flat actions (R, K, action_width) in dataset units
        (the decoder's mean); padded entries hold zeros."""
        rest = torch.cat([self._chosen_slots(states, z), z], dim=2) if self.selected_width else z
        return self.decoder.rest(_first_layer(self.dec_state, self.dec_rest_input, _state_features(states), rest))

    def _chosen_slots(self, states: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """(R, K, selected width): the item slot each candidate's z chose, by its robot's own selector (zeros for
        robots without one). A robot's slot keys depend on its state alone, so the selector runs on one state
        against K queries."""
        out = z.new_zeros(*z.shape[:2], self.selected_width)
        for i, selector in enumerate(self.selectors):
            if selector is None:
                continue
            mean, std = self._selector_norms[i]
            s_n = (states[i, : self.shapes[i][0]] - mean) / std
            out[i, :, : selector.width] = selector(s_n[None], z[i])
        return out

    @torch.no_grad()
    def encode(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """states (R, state_width), flat actions (R, K, action_width) -> (R, K, D) unit embeddings, each robot's by
        its own motion encoder (padded columns meet zero weights)."""
        if self.own_encoders is not None:
            return self._encode_one_by_one(states, actions)
        rest = actions
        if max(self.rollout_widths):
            rest = torch.cat([actions, self._rollout_features(states, actions)], dim=2)
        h = _first_layer(self.enc_state, self.enc_rest_input, _state_features(states), rest)
        return F.normalize(self.encoder.rest(h), dim=-1)

    def _encode_one_by_one(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        k = actions.shape[1]
        out = []
        for i, encoder in enumerate(self.own_encoders):
            s = states[i, : self.shapes[i][0]].expand(k, -1)
            with torch.no_grad():
                out.append(encoder(s, self.actions_of(i, actions)))
        return torch.stack(out)

    def _rollout_features(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(R, K, widest rollout): each robot's predicted states for its candidates, zeros for encoders without a
        dynamics model (their weights for these columns are zero)."""
        r, k = actions.shape[:2]
        out = actions.new_zeros(r, k, max(self.rollout_widths))
        if self._stacked_dynamics is None:
            self._stacked_dynamics = _StackedDynamics.from_models(self.dynamics, self.shapes)
        stacked = self._stacked_dynamics
        with_model = [i for i, m in enumerate(self.dynamics) if m is not None]
        rollouts = stacked.rollout(states[with_model], actions[with_model])  # (M, K, H, widest body)
        for j, i in enumerate(with_model):
            model = self.dynamics[i]
            future = rollouts[j, :, : self.shapes[i][1], : model.config.body_dim]
            start = states[i, : self.shapes[i][0]].expand(k, -1)
            out[i, :, : self.rollout_widths[i]] = rollout_block(self.encoder_configs[i], model, start, future)
        return out


@dataclass
class _StackedDynamics:
    """The group's dynamics models (`iail_models.dynamics.ForwardModel`) as one stack, so that a rollout step costs one
    batched matmul per layer for every learner at once instead of one small op chain per learner.

    Each model's layers come folded (`ForwardModel.folded`); bodies and actions are zero-padded to the widest, and the
    features (plain columns, sin and cos of the angles) become weights on [s, sin s, cos s] that are zero where a
    column is not of that kind."""

    first: torch.Tensor  # (M, hidden, 3 B): weights on [s, sin s, cos s]
    action_weight: torch.Tensor  # (M, hidden, A)
    bias: torch.Tensor  # (M, 1, hidden)
    middle: list[tuple[torch.Tensor, torch.Tensor]]  # (M, hidden, hidden), (M, 1, hidden)
    out_weight: torch.Tensor  # (M, B, hidden)
    out_bias: torch.Tensor  # (M, 1, B)
    angle: torch.Tensor  # (M, 1, B) bool
    # Each model's (x, y, theta) columns (`DynamicsConfig.pose`), (M, 1, 3) long, and whether it has them (M, 1, 1):
    # those models' (x, y) increments come in the body frame and are turned into the world's.
    pose: torch.Tensor
    has_pose: torch.Tensor
    low: torch.Tensor  # (M, 1, B)
    high: torch.Tensor
    action_shapes: list[tuple[int, int]]  # each model's (H, A) inside the group's flat actions

    @classmethod
    def from_models(cls, models: list, shapes: list[tuple[int, int, int]]) -> _StackedDynamics:
        used = [(m, shape) for m, shape in zip(models, shapes, strict=True) if m is not None]
        b = max(m.config.body_dim for m, _ in used)
        a = max(m.config.action_dim for m, _ in used)
        linears = [_linears(m.net) for m, _ in used]
        if (
            len({len(ls) for ls in linears}) != 1
            or len(linears[0]) < 2
            or len({ls[0].weight.shape[0] for ls in linears}) != 1
        ):
            raise ValueError("stacked dynamics need the same depth (at least 2 layers) and width for every robot")
        n, hidden = len(used), linears[0][0].weight.shape[0]
        first = torch.zeros(n, hidden, 3 * b)
        action_weight = torch.zeros(n, hidden, a)
        bias = torch.zeros(n, 1, hidden)
        out_weight = torch.zeros(n, b, hidden)
        out_bias = torch.zeros(n, 1, b)
        angle = torch.zeros(n, 1, b, dtype=torch.bool)
        pose = torch.zeros(n, 1, 3, dtype=torch.long)
        has_pose = torch.zeros(n, 1, 1, dtype=torch.bool)
        low, high = torch.full((n, 1, b), -torch.inf), torch.full((n, 1, b), torch.inf)
        middle = [(torch.zeros(n, hidden, hidden), torch.zeros(n, 1, hidden)) for _ in linears[0][1:-1]]
        for i, (m, _) in enumerate(used):
            cfg, layers = m.config, m.folded()
            angles = list(cfg.angles)
            plain = [c for c in range(cfg.body_dim) if c not in cfg.angles]
            bias[i, 0] = layers.bias
            action_weight[i, :, : cfg.action_dim] = layers.actions
            # Feature order in ForwardModel.features: plain columns, then sin of the angles, then their cos.
            w_f, n_plain, n_angles = layers.features, len(plain), len(angles)
            first[i][:, plain] = w_f[:, :n_plain]
            first[i][:, [b + c for c in angles]] = w_f[:, n_plain : n_plain + n_angles]
            first[i][:, [2 * b + c for c in angles]] = w_f[:, n_plain + n_angles :]
            for (w, bb), (lw, lb) in zip(middle, layers.middle, strict=True):
                w[i], bb[i, 0] = lw, lb
            out_weight[i, : cfg.body_dim] = layers.out
            out_bias[i, 0, : cfg.body_dim] = layers.out_bias
            angle[i, 0, angles] = True
            if cfg.pose:
                pose[i, 0], has_pose[i] = torch.tensor(cfg.pose), True
            low[i, 0, : cfg.body_dim], high[i, 0, : cfg.body_dim] = m.bounds()
        shapes_used = [(h, a_) for _, (_, h, a_) in used]
        return cls(
            first, action_weight, bias, middle, out_weight, out_bias, angle, pose, has_pose, low, high, shapes_used
        )

    def rollout(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """states (M, state_width) and flat actions (M, K, action_width) of the robots with a model -> the predicted
        states after each action (M, K, longest horizon, widest body); a robot with a shorter horizon runs on
        zero commands after its own, and those steps are not read."""
        m, k = actions.shape[:2]
        b, steps = self.low.shape[2], max(h for h, _ in self.action_shapes)
        acts = actions.new_zeros(m, k, steps, self.action_weight.shape[2])
        for i, (h, a) in enumerate(self.action_shapes):
            acts[i, :, :h, :a] = actions[i, :, : h * a].reshape(k, h, a)
        # Every action's share of the first layer at once: (M, K, H, hidden).
        pre = torch.baddbmm(self.bias, acts.reshape(m, k * steps, -1), self.action_weight.transpose(1, 2))
        pre = pre.reshape(m, k, steps, -1)
        x = states[:, None, :b].expand(m, k, b).contiguous()
        first, out_weight = self.first.transpose(1, 2), self.out_weight.transpose(1, 2)
        turn = self._pose_index(k)
        out = []
        for t in range(steps):
            h = torch.baddbmm(pre[:, :, t], torch.cat([x, torch.sin(x), torch.cos(x)], dim=2), first)
            for w, bias in self.middle:
                h = torch.baddbmm(bias, F.silu(h), w.transpose(1, 2))
            x = x + self._into_world(x, torch.baddbmm(self.out_bias, F.silu(h), out_weight), turn)
            x = torch.where(self.angle, torch.remainder(x + torch.pi, 2 * torch.pi) - torch.pi, x)
            x = torch.clamp(x, self.low, self.high)
            out.append(x)
        return torch.stack(out, dim=2)

    def _pose_index(self, k: int) -> tuple[torch.Tensor, ...] | None:
        """The (x, y, theta) columns as gather indices over K candidates (each (M, K, 1)), once per rollout; None
        when no model of the group learns in the body frame."""
        if not bool(self.has_pose.any()):
            return None
        return tuple(self.pose[:, :, j : j + 1].expand(-1, k, 1) for j in range(3))

    def _into_world(self, x: torch.Tensor, increment: torch.Tensor, turn: tuple[torch.Tensor, ...] | None):
        """(M, K, B) increments from states x, with the body-frame (x, y) ones turned by the heading (as
        `ForwardModel._into_world`); `turn`: `_pose_index`'s."""
        if turn is None:
            return increment
        ix, iy, it = turn
        theta = x.gather(2, it)
        c, s = torch.cos(theta), torch.sin(theta)
        dx, dy = increment.gather(2, ix), increment.gather(2, iy)
        turned = increment.scatter(2, ix, c * dx - s * dy).scatter(2, iy, s * dx + c * dy)
        return torch.where(self.has_pose, turned, increment)


def _fold_output(mlp: _StackedMLP, mean: torch.Tensor, std: torch.Tensor) -> None:
    """out * std + mean folded into the last layer (mean, std: (R, 1, out))."""
    mlp.weights[-1] = mlp.weights[-1] * std.transpose(1, 2)
    mlp.biases[-1] = mlp.biases[-1] * std + mean


def _split_first_layer(mlp: _StackedMLP, state_width: int, state_norm, rest_norm=None):
    """The first layer as (state weights with bias (R, H, S), (R, 1, H)) and the weights of the rest of its input
    (z or actions), each with its normalisation folded in; `mlp.rest` then runs the remaining layers."""
    w, b = mlp.weights[0], mlp.biases[0]
    w_state, w_rest = w[:, :, :state_width], w[:, :, state_width:]
    mean, std = state_norm
    w_state = w_state / std  # (R, H, S) / (R, 1, S)
    b = b - torch.bmm(mean, w_state.transpose(1, 2))
    if rest_norm is not None:
        r_mean, r_std = rest_norm
        w_rest = w_rest / r_std
        b = b - torch.bmm(r_mean, w_rest.transpose(1, 2))
    return (w_state, b), w_rest


def _state_features(states: torch.Tensor) -> torch.Tensor:
    """(R, S) -> (R, 3 S): [s | sin s | cos s], once per robot and step (the weights pick the angle columns)."""
    return torch.cat([states, torch.sin(states), torch.cos(states)], dim=1)


def _first_layer(state_part, rest_weight: torch.Tensor, states: torch.Tensor, rest: torch.Tensor) -> torch.Tensor:
    """(R, K, H): W_state s (once per robot, as a bias) + W_rest x (per candidate)."""
    w_state, b = state_part
    per_robot = torch.baddbmm(b, states.unsqueeze(1), w_state.transpose(1, 2))
    return torch.baddbmm(per_robot, rest, rest_weight.transpose(1, 2))


def shape_signature(generator: nn.Module, encoder: nn.Module) -> tuple:
    """Robots with equal signatures have networks of the same body sizes and hidden layers and share a group at any
    fleet size without padding a candidate's inputs (angle features differ freely: they are computed per robot)."""
    g = generator.config
    return (g.state_dim, g.horizon, g.action_dim, encoder.config.rollout_dim, *hidden_signature(generator, encoder))


def hidden_signature(generator: nn.Module, encoder: nn.Module) -> tuple:
    """Robots with equal hidden layers (any input and output sizes) can share a padded group."""

    def hidden(net: nn.Sequential) -> tuple:
        layers = _linears(net)
        return tuple(tuple(m.weight.shape) for m in layers[1:-1]), layers[0].weight.shape[0], layers[-1].weight.shape[1]

    embed = _linears(encoder.net)[-1].weight.shape[0]
    return hidden(generator.decoder), hidden(encoder.net), embed, generator.config.latent_dim


def build_groups(
    generators: dict[str, nn.Module], encoders: dict[str, nn.Module], merge: bool = False
) -> list[BatchedGroup]:
    """Exact-shape groups, or (`merge`) bodies with equal hidden layers sharing padded groups."""
    signature = hidden_signature if merge else shape_signature
    by_sig: dict[tuple, list[str]] = {}
    for robot in generators:
        by_sig.setdefault(signature(generators[robot], encoders[robot]), []).append(robot)
    return [
        BatchedGroup(robots, [generators[r] for r in robots], [encoders[r] for r in robots])
        for robots in by_sig.values()
    ]
