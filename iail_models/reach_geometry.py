"""Where a motion's end effectors pass the perceived items: the distance from each effector to each item slot after
every action, with the effector where the robot's learned-dynamics rollout puts it (`iail_models.dynamics`). An
input a motion encoder may read beside the rollout (`MotionEncoderConfig.reach`).

Why: whether a pick grasps or misses is a matter of a few centimetres between the closing hand and the item, and it
is decided by the plan, not by the execution's noise. At the team world's picking steps (the large quickstart's
three trainings, world seed 0; Pepper's 64 best passing candidates at 41 steps, each executed 8 times under noise and
once without), a plan that grasps without noise grasped under noise 91% of the time (median over the steps) and one
that misses 7%. Yet Pepper's motion encoder ranked misses first: 39% of its passing candidates grasped, against 94%
of Single-Arm's. For a mobile robot the distance is a product of rotations and sums over the whole path (the item is
perceived in the body frame at the start, the hand is commanded in the body frame as it moves), which an MLP over the
flat rollout learns only roughly. Here it is computed, and the encoder learns what to make of it: with it 60% of
Pepper's passing candidates grasped, and 98% of Single-Arm's (docs/lab-notebook.md, "Stop 47").

The state's column names say what is where, as the simulated worlds write them:
- an effector is a triple `P_x, P_y, P_z` of body columns (`hand_`, `ee_`, `left_`, `right_`);
- a mobile base is `x, y, theta` beside it; its effectors are in the body frame, the items in the body frame of the
  start state (`TeamWorld._local`). Without one, effectors and items share the fixed base's frame;
- the items are the state's item block (`iail_models.item_selection.item_slot_columns`: x, y, z first in each slot,
  the slot's last value 1 when an item is there), as the robot's camera reports them: `ReachGeometry.calibrated`
  fits the camera's frame against the hand's on the experts' grasps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import torch

from iail_models.item_selection import item_slot_columns

POSE = ("x", "y", "theta")
# What an empty slot's distance reads as: farther than any reach.
ABSENT = 3.0
# Distances enter as log(d + FLOOR), centred at d = 0.09 m and scaled to about [-1, 1.5] (0 m -> -1, 1 m -> 1): the
# centimetres near an item are what decide a grasp, the metres far from it hardly matter.
FLOOR = 0.01
CENTRE = math.log(0.1)
# The camera fit (`ReachGeometry.calibrated`).
MIN_GRASPS = 8
CONSENSUS_SAMPLE = 3000  # candidate offsets compared pairwise
CONSENSUS_RADIUS = 0.03  # metres within which two grasps agree
FIT_ROUNDS = 4
INLIER_SHARE = 0.9  # the share of grasps, those nearest their item, that each round of the fit uses


@dataclass(frozen=True)
class ReachGeometry:
    """Column indices into the state: the effectors' (x, y, z) triples, the mobile base's (x, y, theta) or (), and
    the item block as (first column, slots, slot width)."""

    effectors: tuple[tuple[int, int, int], ...]
    items: tuple[int, int, int]
    pose: tuple[int, ...] = ()
    # The perceived item positions into the effectors' frame, x -> A x + b, as 12 numbers (A row by row, then b):
    # the camera's extrinsics, fitted on the experts' grasps (`calibrated`). The identity until then.
    camera: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)

    @property
    def width(self) -> int:
        """Features per step: one distance per effector and slot."""
        return len(self.effectors) * self.items[1]

    @property
    def body_columns(self) -> int:
        """How many leading state columns the rollout must predict for these features."""
        return 1 + max([c for triple in self.effectors for c in triple] + list(self.pose))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ReachGeometry:
        """From the dict `dataclasses.asdict` gives (a bundle's stored encoder config)."""
        effectors = tuple(tuple(int(c) for c in e) for e in data["effectors"])
        camera = tuple(float(v) for v in data.get("camera", cls.__dataclass_fields__["camera"].default))
        return cls(effectors, tuple(data["items"]), tuple(data.get("pose", ())), camera)

    def distances(self, states: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
        """Start states (N, S) and the predicted body states after each action (N, H, B), in the dataset's units ->
        (N, H, effectors, slots) metres from each effector to each perceived item (ABSENT for an empty slot)."""
        items, present = self.perceived_items(states)
        effectors = self.effector_paths(states, future)
        d = torch.linalg.vector_norm(effectors[:, :, :, None, :] - items[:, None, None, :, :], dim=-1)
        return torch.where(present[:, None, None, :], d, torch.full_like(d, ABSENT))

    def perceived_items(self, states: torch.Tensor, calibrated: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, slots, 3) item positions (through the camera's fit unless not `calibrated`) and (N, slots) presence."""
        first, slots, width = self.items
        block = states[:, first : first + slots * width].reshape(-1, slots, width)
        xyz, present = block[..., :3], block[..., width - 1] > 0.5
        if calibrated:
            a = torch.tensor(self.camera[:9], dtype=xyz.dtype).reshape(3, 3)
            xyz = xyz @ a.T + torch.tensor(self.camera[9:], dtype=xyz.dtype)
        return xyz, present

    def effector_paths(self, states: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
        """(N, H, effectors, 3): each effector after each action, in the start state's frame."""
        effectors = torch.stack([future[..., list(e)] for e in self.effectors], dim=2)  # (N, H, E, 3)
        if not self.pose:
            return effectors
        ix, iy, it = self.pose
        theta0 = states[:, it][:, None, None]
        turn = future[..., it][..., None] - theta0  # (N, H, 1): how far the body turned since the start
        c, s = torch.cos(turn), torch.sin(turn)
        hx, hy = effectors[..., 0], effectors[..., 1]
        # The effector in the body frame at t, into the start's body frame: rotate by the turn, then add the base's
        # displacement seen from the start frame.
        dx = (future[..., ix] - states[:, ix][:, None])[..., None]
        dy = (future[..., iy] - states[:, iy][:, None])[..., None]
        c0, s0 = torch.cos(theta0), torch.sin(theta0)
        x = c0 * dx + s0 * dy + c * hx - s * hy
        y = -s0 * dx + c0 * dy + s * hx + c * hy
        return torch.stack([x, y, effectors[..., 2]], dim=-1)

    def calibrated(self, states: torch.Tensor, frames: torch.Tensor, holding: list[int]) -> tuple[ReachGeometry, float]:
        """This geometry with its camera fitted on recorded runs, and the fit's median residual in metres.

        `states` (N, S) are the runs' starts, `frames` (N, H, B) their recorded body states, `holding` each
        effector's holding column. Where a holding column rises, the effector has just closed on an item, so that
        item's perceived position maps to the effector's there. Which item is not recorded: the translation most
        grasps agree on comes first (each grasp offers effector - item for every present item; the right ones
        coincide, the others scatter), then a fit on the items each grasp lies nearest, a few times over. The fit is
        a camera's: a turn about the vertical, one scale and a shift (`_similarity`); a general affine map is not
        determined where a table's items all lie at one height or along one line. Where every run shows the same
        items at the same places (a full table), a turned camera cannot be told from a reordering of the places, and
        only a shift is found for sure: the team world's cameras are shifted, by their height.

        Why fitted: a robot's camera reports items in its own frame (the team world's at the camera's height, the
        picking world's UR5 cameras turned and scaled), and a distance to the hand needs them in the hand's frame.
        """
        paths = self.effector_paths(states, frames)
        raw, present = self.perceived_items(states, calibrated=False)
        hands, items, shown = [], [], []
        for e, column in enumerate(holding):
            h = frames[:, :, column] > 0.5
            rows, steps = torch.nonzero(h[:, 1:] & ~h[:, :-1], as_tuple=True)
            hands.append(paths[rows, steps + 1, e])
            items.append(raw[rows])
            shown.append(present[rows])
        hand, item, mask = torch.cat(hands), torch.cat(items), torch.cat(shown)
        if len(hand) < MIN_GRASPS:
            raise ValueError(f"the reach geometry's camera fit needs at least {MIN_GRASPS} grasps, got {len(hand)}")
        offsets = (hand[:, None, :] - item)[mask]  # (C, 3)
        sample = offsets[torch.randperm(len(offsets), generator=torch.Generator().manual_seed(0))[:CONSENSUS_SAMPLE]]
        support = (torch.cdist(sample, sample) < CONSENSUS_RADIUS).sum(1)

        def nearest(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            """Each grasp's distance to its nearest present item through x -> A x + b, and which item."""
            d = torch.linalg.vector_norm(hand[:, None, :] - (item @ a.T + b), dim=-1)
            return d.masked_fill(~mask, torch.inf).min(dim=1)

        a, b = torch.eye(3, dtype=hand.dtype), sample[int(support.argmax())]
        for _ in range(FIT_ROUNDS):
            nearest_d, k = nearest(a, b)
            keep = nearest_d <= torch.quantile(nearest_d[torch.isfinite(nearest_d)], INLIER_SHARE)
            a, b = _similarity(item[torch.arange(len(item)), k][keep], hand[keep])
        camera = tuple(float(v) for v in torch.cat([a.reshape(-1), b]))
        return replace(self, camera=camera), float(nearest(a, b)[0].median())

    def features(self, states: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
        """(N, H * width): the distances as the encoder reads them (see FLOOR), flat."""
        d = self.distances(states, future)
        return ((torch.log(d + FLOOR) - CENTRE) / -CENTRE).flatten(1)


def reach_geometry_of(state_names: list[str], body_dim: int) -> ReachGeometry | None:
    """The geometry a robot's state names give (its camera not yet fitted), or None when its body has no effector or
    its state no item block (a base without a hand, a drone)."""
    items = item_slot_columns(state_names)
    body = list(state_names[:body_dim])
    effectors = tuple((body.index(f"{p}_x"), body.index(f"{p}_y"), body.index(f"{p}_z")) for p in _prefixes(body))
    if items is None or not effectors:
        return None
    pose = tuple(body.index(c) for c in POSE) if all(c in body for c in POSE) else ()
    return ReachGeometry(effectors, items, pose)


def holding_columns(state_names: list[str], body_dim: int) -> list[int]:
    """Each effector's holding column (`P_holding`, or the body's one `holding`), in `reach_geometry_of`'s order;
    one line naming what is missing otherwise."""
    body = list(state_names[:body_dim])
    out = []
    for p in _prefixes(body):
        name = f"{p}_holding" if f"{p}_holding" in body else "holding"
        if name not in body:
            raise ValueError(f"effector {p!r} has no holding column ({p}_holding or holding) in {body}")
        out.append(body.index(name))
    return out


def _prefixes(body: list[str]) -> list[str]:
    """The P of every complete `P_x, P_y, P_z` triple among the body's columns, in column order."""
    return [n[:-2] for n in body if n.endswith("_x") and len(n) > 2 and f"{n[:-2]}_y" in body and f"{n[:-2]}_z" in body]


def _similarity(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The least-squares y = A x + b (both (G, 3)) with A a turn about z times one scale: in the plane as complex
    numbers, y = a x + t with a = scale * e^(i yaw), in closed form; then the heights' shift at that scale."""
    xc = torch.complex(x[:, 0].double(), x[:, 1].double())
    yc = torch.complex(y[:, 0].double(), y[:, 1].double())
    xm, ym = xc.mean(), yc.mean()
    a = ((yc - ym) * (xc - xm).conj()).sum() / (xc - xm).abs().square().sum().clamp_min(1e-12)
    t = ym - a * xm
    scale = a.abs()
    turn = torch.tensor([[a.real, -a.imag, 0.0], [a.imag, a.real, 0.0], [0.0, 0.0, scale]], dtype=torch.float64)
    shift = torch.stack([t.real, t.imag, (y[:, 2].double() - scale * x[:, 2].double()).mean()])
    return turn.to(x.dtype), shift.to(x.dtype)
