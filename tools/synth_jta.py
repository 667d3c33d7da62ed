#!/usr/bin/python3
"""Synthetic JTA-like pedestrian 3D box tracks in the PV-LSTM CSV form: JTA, the paper's
main data set, is licence-gated, so this makes data of the same geometry and statistics
for development and for the shipped demo weights.

A static, level camera (x right, y down, z forward, metres; MODEL below holds the fixed
parameters) sees pedestrians in its frustum, out to --far, at --fps; a track ends when
its pelvis leaves it. Each walks at a preferred speed (--walk-speed) with
acceleration-limited starts and stops, turns smoothly towards a heading that jumps at
random, stops at random (--stop-rate) and then may sit down (--sit-prob) and stand up
again; some start standing or seated. A 19-joint stick figure scaled by the pedestrian's
height swings legs and arms with the gait, stands with its lowest joint on the ground and
flexes hips and knees when sitting. Box: the joints' min/max padded like the JTA
preprocessor (10 % width, 15 % height, 10 % depth), rounded to 4 decimals. Attribute per
frame: 'sitting_lying_down' past half the sitting posture, else 'moving' above
moving_threshold, else 'standing'.

Splits come from independent streams of --seed: train/val/test pedestrians differ, and
the tracks do not depend on the window lengths (15x15 and 15x60 files share pedestrians).
Windows of observe + predict frames every --stride frames are written to
<out-dir>/synth_jta_<split>_<observe>_<predict>_<stride>.csv.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from box_csv import Sample, samples_dir, write_samples  # noqa: E402

SPLITS: tuple[str, ...] = ("train", "val", "test")

# The model's fixed parameters (m, s, m/s, degrees): speed change limit (m/s^2), the
# durations of a stop, of sitting and of sitting down or getting up, deliberate turns per
# second of walking, the fastest heading change (deg/s), the simulated time before a
# pedestrian leaves, heights of pedestrians and camera, the camera's field of view and
# nearest depth, the speed of 'moving', and the shares of tracks that start at rest or
# seated.
MODEL = {"accel": 1.0, "stand_seconds": (1.0, 4.0), "sit_seconds": (2.0, 8.0), "sit_transition": 1.2,
         "turn_rate": 0.15, "max_turn_deg_s": 90.0, "track_seconds": (6.0, 20.0), "height": (1.5, 1.95),
         "camera_height": (1.6, 1.9), "hfov_deg": 80.0, "near": 2.0, "moving_threshold": 0.2,
         "start_standing": 0.15, "start_sitting": 0.08}

# Modes of the motion state machine.
WALK, STAND, SIT_DOWN, SIT, STAND_UP = range(5)

# Joint order of the stick figure's arrays.
JOINTS: tuple[str, ...] = (
    "head_top", "head", "neck", "chest", "pelvis",
    "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist",
    "l_hip", "l_knee", "l_ankle", "l_toe", "r_hip", "r_knee", "r_ankle", "r_toe",
)

# Body proportions as fractions of the standing height (Winter's anthropometric table).
THIGH, SHANK, ANKLE_H, TOE_FWD = 0.245, 0.246, 0.039, 0.11
HIP_HALF, SHOULDER_HALF = 0.06, 0.129
PELVIS_TO_CHEST, PELVIS_TO_NECK, NECK_TO_HEAD, NECK_TO_TOP = 0.19, 0.34, 0.06, 0.13
SHOULDER_BELOW_NECK, UPPER_ARM, FOREARM = 0.052, 0.186, 0.146


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def simulate(rng: np.random.Generator, cfg: argparse.Namespace) -> dict[str, np.ndarray]:
    """Ground motion of one pedestrian until it leaves the view or its time is up, per
    frame: x, z (ground position), psi (heading in the x-z plane), v (speed), sit
    (sitting posture 0..1)."""
    dt = 1.0 / cfg.fps
    tan_half = math.tan(math.radians(cfg.hfov_deg) / 2.0)
    z = rng.uniform(cfg.near + 1.0, cfg.far - 3.0)
    w = SimpleNamespace(z=z, x=rng.uniform(-1.0, 1.0) * max(z * tan_half - 1.0, 0.5))
    w.psi = w.psi_goal = rng.uniform(-math.pi, math.pi)
    w.v_pref = rng.uniform(*cfg.walk_speed)
    n = int(round(rng.uniform(*cfg.track_seconds) * cfg.fps))
    u = rng.random()
    if u < cfg.start_sitting:
        w.mode, w.sit, w.timer, w.v = SIT, 1.0, rng.uniform(*cfg.sit_seconds), 0.0
    elif u < cfg.start_sitting + cfg.start_standing:
        w.mode, w.sit, w.timer, w.v = STAND, 0.0, rng.uniform(*cfg.stand_seconds), 0.0
    else:
        w.mode, w.sit, w.timer, w.v = WALK, 0.0, 0.0, w.v_pref
    w.may_sit = True
    w.wobble = 0.0  # slow heading noise (an Ornstein-Uhlenbeck turn rate), rad/s
    w.speed_noise = 0.0
    max_turn = math.radians(cfg.max_turn_deg_s)
    rows = []
    for _ in range(n):
        if not (cfg.near < w.z < cfg.far and abs(w.x) < w.z * tan_half):
            break
        rows.append((w.x, w.z, w.psi, w.v, w.sit))
        _next_mode(w, rng, cfg, dt)
        # Speed: acceleration-limited approach to the target, so starts and stops are smooth.
        w.speed_noise += -w.speed_noise * dt / 2.0 + 0.03 * math.sqrt(dt) * rng.standard_normal()
        target = w.v_pref * (1.0 + w.speed_noise) if w.mode == WALK else 0.0
        w.v = max(w.v + float(np.clip(target - w.v, -cfg.accel * dt, cfg.accel * dt)), 0.0)
        # Heading: rate-limited turn towards the goal plus a small wobble; none when seated.
        if w.mode in (WALK, STAND):
            w.wobble += -w.wobble * dt + math.radians(8.0) * math.sqrt(2.0 * dt) * rng.standard_normal()
            rate = float(np.clip(2.0 * _wrap(w.psi_goal - w.psi), -max_turn, max_turn))
            w.psi += (rate + w.wobble * min(1.0, w.v / 0.5)) * dt
        w.x += w.v * math.cos(w.psi) * dt
        w.z += w.v * math.sin(w.psi) * dt
    return dict(zip(("x", "z", "psi", "v", "sit"), np.array(rows, dtype=float).reshape(-1, 5).T.copy()))


def _next_mode(w: SimpleNamespace, rng: np.random.Generator, cfg: argparse.Namespace, dt: float) -> None:
    """The motion state machine: walking people stop at random; stopped people walk on or sit."""
    if w.mode == WALK:
        if rng.random() < cfg.stop_rate * dt:
            w.mode, w.timer = STAND, rng.uniform(*cfg.stand_seconds)
        elif rng.random() < cfg.turn_rate * dt:
            w.psi_goal = w.psi + rng.choice((-1.0, 1.0)) * rng.uniform(math.radians(20), math.radians(120))
    elif w.mode == STAND:
        if w.v < 0.02:
            w.timer -= dt
        if w.timer <= 0.0:
            if w.may_sit and rng.random() < cfg.sit_prob:
                w.mode = SIT_DOWN
            else:
                w.mode, w.may_sit = WALK, True
                w.psi_goal = w.psi + rng.uniform(-math.pi, math.pi)
    elif w.mode == SIT_DOWN:
        w.sit = min(1.0, w.sit + dt / cfg.sit_transition)
        if w.sit >= 1.0:
            w.mode, w.timer = SIT, rng.uniform(*cfg.sit_seconds)
    elif w.mode == SIT:
        w.timer -= dt
        if w.timer <= 0.0:
            w.mode = STAND_UP
    elif w.mode == STAND_UP:
        w.sit = max(0.0, w.sit - dt / cfg.sit_transition)
        if w.sit <= 0.0:
            # A short pause after getting up, then walk away (no second sit-down).
            w.mode, w.timer, w.may_sit = STAND, rng.uniform(0.3, 1.0), False


def _rot(fwd: np.ndarray, up: np.ndarray, angle: np.ndarray, length: float | np.ndarray,
         ) -> tuple[np.ndarray, np.ndarray]:
    """Offset of a segment of `length` hanging `angle` radians forward of straight down."""
    return fwd + length * np.sin(angle), up - length * np.cos(angle)


def joints_body(track: dict[str, np.ndarray], height: float, phase0: float, cfg: argparse.Namespace) -> np.ndarray:
    """Joint positions [T, J, 3] in the body frame (forward, up, left), feet on the ground."""
    dt = 1.0 / cfg.fps
    v, sit_lin = track["v"], track["sit"]
    sit = sit_lin * sit_lin * (3.0 - 2.0 * sit_lin)  # smoothstep: posture eases in and out
    # Cadence follows the speed (longer, quicker steps when faster); the amplitude of the
    # swing goes to zero at rest so a standing figure is upright with arms down.
    step_len = 0.41 * height * np.sqrt(np.clip(v / 1.3, 0.3, 1.3))
    phase = phase0 + np.cumsum(2.0 * math.pi * v / (2.0 * step_len) * dt)
    amp = np.clip(v / 1.3, 0.0, 1.25)
    T = len(v)
    J = np.zeros((T, len(JOINTS), 3))
    H = height
    lean = 0.05 * amp + 0.45 * np.sin(math.pi * sit) + 0.15 * sit
    sway = 0.012 * H * amp * np.sin(phase)
    ix = {n: k for k, n in enumerate(JOINTS)}

    def put(name: str, f: np.ndarray, u: np.ndarray, l: np.ndarray | float) -> None:
        J[:, ix[name], 0], J[:, ix[name], 1], J[:, ix[name], 2] = f, u, l

    zero = np.zeros(T)
    put("pelvis", zero, zero, sway)
    # Trunk: rotated forward about the pelvis by the lean angle.
    for name, d in (("chest", PELVIS_TO_CHEST), ("neck", PELVIS_TO_NECK),
                    ("head", PELVIS_TO_NECK + NECK_TO_HEAD), ("head_top", PELVIS_TO_NECK + NECK_TO_TOP)):
        put(name, d * H * np.sin(lean), d * H * np.cos(lean), sway)
    sh_d = (PELVIS_TO_NECK - SHOULDER_BELOW_NECK) * H
    for side, sign, ph in (("l", 1.0, phase), ("r", -1.0, phase + math.pi)):
        # Legs: hip flexion swings +-20 deg; the knee flexes in the forward swing
        # (cos(phase) > 0) up to ~57 deg; sitting adds 90 deg at both joints.
        hip_a = amp * 0.35 * np.sin(ph) + sit * (math.pi / 2.0)
        knee_f = amp * (0.1 + 0.9 * np.maximum(0.0, np.cos(ph)) ** 2) + sit * (math.pi / 2.0)
        lat = sign * HIP_HALF * H + sway
        put(f"{side}_hip", zero, zero, lat)
        kf, ku = _rot(zero, zero, hip_a, THIGH * H)
        put(f"{side}_knee", kf, ku, lat)
        af, au = _rot(kf, ku, hip_a - knee_f, SHANK * H)
        put(f"{side}_ankle", af, au, lat)
        put(f"{side}_toe", af + TOE_FWD * H, au - ANKLE_H * H, lat)
        # Arms swing against the same-side leg; elbows bend more in the backswing and
        # when seated (forearms towards the thighs).
        sf, su = sh_d * np.sin(lean), sh_d * np.cos(lean)
        slat = sign * SHOULDER_HALF * H + sway
        arm_a = -amp * 0.3 * np.sin(ph) + sit * 0.3
        elbow = 0.2 + 0.3 * amp * np.maximum(0.0, -np.sin(ph)) + sit * 0.9
        put(f"{side}_shoulder", sf, su, slat)
        ef, eu = _rot(sf, su, arm_a, UPPER_ARM * H)
        put(f"{side}_elbow", ef, eu, slat + sign * 0.02 * H)
        wf, wu = _rot(ef, eu, arm_a + elbow, FOREARM * H)
        put(f"{side}_wrist", wf, wu, slat + sign * 0.03 * H)
    # Ground contact: the lowest joint (a toe) rests on the floor, which makes the pelvis
    # bob with the stance leg and drop when sitting.
    J[:, :, 1] -= J[:, :, 1].min(axis=1, keepdims=True)
    return J


def to_camera(J: np.ndarray, track: dict[str, np.ndarray], camera_height: float) -> np.ndarray:
    """Body-frame joints to the camera frame (x right, y down, z forward)."""
    c, s = np.cos(track["psi"])[:, None], np.sin(track["psi"])[:, None]
    f, u, l = J[:, :, 0], J[:, :, 1], J[:, :, 2]
    # forward = (c, 0, s); up = (0, -1, 0); left = up x forward = (-s, 0, c).
    x = track["x"][:, None] + f * c - l * s
    z = track["z"][:, None] + f * s + l * c
    y = camera_height - u
    return np.stack([x, y, z], axis=-1)


def jta_boxes(P: np.ndarray) -> np.ndarray:
    """[T, J, 3] joints -> [T, 6] padded boxes, as the public JTA preprocessor makes them."""
    lo, hi = P.min(axis=1), P.max(axis=1)
    inc = (hi - lo) * np.array([0.10, 0.15, 0.10]) / 2.0
    lo, hi = lo - inc, hi + inc
    size = np.round(hi - lo, 4)
    centre = np.round(lo + size / 2.0, 4)
    return np.concatenate([centre, size], axis=1)


def attributes(track: dict[str, np.ndarray], threshold: float) -> list[str]:
    return ["sitting_lying_down" if s > 0.5 else "moving" if v > threshold else "standing"
            for s, v in zip(track["sit"], track["v"])]


@dataclass
class Track:
    ped_id: str
    scene: str
    start_frame: int
    boxes: np.ndarray
    attrs: list[str]


def make_split(seed: int, split_index: int, scenes: int, peds: int, seq_frames: int, cfg: argparse.Namespace) -> list[Track]:
    # One stream per split, spawned from --seed: splits never share pedestrians and the
    # tracks do not depend on the window settings.
    rng = np.random.default_rng([seed, split_index])
    tracks = []
    for k in range(scenes):
        scene = f"seq_{SPLITS[split_index]}_{k:03d}"
        cam_h = rng.uniform(*cfg.camera_height)
        for p in range(peds):
            tr = simulate(rng, cfg)
            if len(tr["v"]) < 2:
                continue
            h = float(np.clip(rng.normal(sum(cfg.height) / 2.0, (cfg.height[1] - cfg.height[0]) / 6.0), *cfg.height))
            J = joints_body(tr, h, rng.uniform(0.0, 2.0 * math.pi), cfg)
            boxes = jta_boxes(to_camera(J, tr, cam_h))
            tracks.append(Track(f"{scene}_{p}", scene, int(rng.integers(0, seq_frames)), boxes,
                                attributes(tr, cfg.moving_threshold)))
    return tracks


def windows(tracks: list[Track], observe: int, predict: int, stride: int) -> list[Sample]:
    L = observe + predict
    out = []
    for t in tracks:
        for s in range(0, len(t.attrs) - L + 1, stride):
            frames = list(range(t.start_frame + s, t.start_frame + s + L))
            out.append(Sample(t.ped_id, t.scene, frames, t.boxes[s:s + L].tolist(), t.attrs[s:s + L], observe))
    return out


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=_Formatter)
    p.add_argument("--out-dir", default=samples_dir("synth"),
                   help="where to write the CSV files ($BBOXPRED_SAMPLES/synth, else out/samples/synth)")
    p.add_argument("--observe", type=int, default=15, help="observed frames T_obs")
    p.add_argument("--predict", type=int, default=15, help="predicted frames T_pred")
    p.add_argument("--stride", type=int, default=5, help="frames between window starts")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--scenes", type=int, nargs=3, default=[30, 8, 8], metavar=("TRAIN", "VAL", "TEST"),
                   help="scenes (camera placements) per split")
    p.add_argument("--peds-per-scene", type=int, default=10, help="pedestrians per scene")
    p.add_argument("--sequence-seconds", type=float, default=30.0,
                   help="length of a scene's video, in which track start frames are drawn")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate")
    p.add_argument("--walk-speed", type=float, nargs=2, default=[1.0, 1.6], metavar=("MIN", "MAX"),
                   help="preferred walking speed range, m/s")
    p.add_argument("--stop-rate", type=float, default=0.06, help="stops per second of walking")
    p.add_argument("--sit-prob", type=float, default=0.3, help="probability that a stop ends sitting down")
    p.add_argument("--far", type=float, default=30.0, help="farthest visible depth, m")
    a = p.parse_args(argv)
    if a.observe < 2 or a.predict < 1 or a.stride < 1:
        p.error("need --observe >= 2, --predict >= 1, --stride >= 1")
    values = {k: v if isinstance(v, list) else [v] for k, v in vars(a).items() if isinstance(v, (float, list))}
    infinite = [k for k, v in values.items() if not all(math.isfinite(x) for x in v)]
    if infinite:
        p.error("out of range: " + ", ".join("--" + k.replace("_", "-") for k in infinite) + " (not finite)")
    if a.far <= MODEL["near"] + 4.0:
        p.error(f"--far must exceed the nearest depth, {MODEL['near']:g} m, by more than 4 m (spawn margin)")
    checks = {"fps": a.fps > 0, "peds_per_scene": a.peds_per_scene > 0,
              "sequence_seconds": a.sequence_seconds > 0,
              **{f"scenes {s}": n >= 1 for s, n in zip(SPLITS, a.scenes)}, "stop_rate": a.stop_rate >= 0,
              "sit_prob": 0 <= a.sit_prob <= 1, "walk_speed": 0 < a.walk_speed[0] <= a.walk_speed[1]}
    bad = [n for n, ok in checks.items() if not ok]
    if bad:
        p.error("out of range: " + ", ".join("--" + b.replace("_", "-") for b in bad)
                + " (rates >= 0, shares in [0, 1], ranges 0 < MIN <= MAX, at least one scene per split)")
    return argparse.Namespace(**MODEL, **vars(a))


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    os.makedirs(a.out_dir, exist_ok=True)
    seq_frames = int(round(a.sequence_seconds * a.fps))
    t0 = time.time()
    for i, split in enumerate(SPLITS):
        tracks = make_split(a.seed, i, a.scenes[i], a.peds_per_scene, seq_frames, a)
        samples = windows(tracks, a.observe, a.predict, a.stride)
        path = os.path.join(a.out_dir, f"synth_jta_{split}_{a.observe}_{a.predict}_{a.stride}.csv")
        write_samples(path, samples)
        frames = [x for t in tracks for x in t.attrs]
        share = {name: frames.count(name) / max(len(frames), 1) for name in ("standing", "moving", "sitting_lying_down")}
        sizes = np.concatenate([t.boxes[:, 3:] for t in tracks])
        print(f"{split:<5} {len(tracks):>4} tracks {len(frames):>7} frames -> {len(samples):>6} samples "
              f"(standing {share['standing']:.1%}, moving {share['moving']:.1%}, "
              f"sitting {share['sitting_lying_down']:.1%}; w/h/d mean {np.round(sizes.mean(0), 3).tolist()}) -> {path}")
    print(f"done in {time.time() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
