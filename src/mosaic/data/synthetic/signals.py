"""Signals of the synthetic CY101: camera frames, sound and joint torques that follow an object's
properties.

What each sense can tell (so that the paper's qualitative findings can be checked):

* frames (every behavior, ``look`` included): colour, size, shape, transparency, shininess. The
  arm's and the object's motion is the same for every object, so weight, hardness and deformability
  are NOT visible;
* torques: weight loads the shoulder/elbow while the object is lifted (``lift_slow``, ``hold``,
  ``shake``, ``low_drop`` before the release) and resists ``push``; stiffness (hardness,
  deformability) sets the force profile of ``crush`` (press), ``poke``, ``tap`` and the squeeze of
  ``grasp``; brittle objects break;
* sound: impacts (``tap``, ``low_drop``, ``poke``, and the contact of ``crush``) ring with the
  material's modes (metal high and long, foam low and short), damped and darkened by softness;
  ``push`` scrapes with the material's band; ``shake`` rattles when the object is ``full``. A robot
  motor hum and noise are always there.

Each trial varies: its length (about +-12%), position, lighting, noise, and the object's readings.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from mosaic.catalog import ObjectInfo

#: CY101 average frame counts per behavior (10 fps), scaled by ``time_scale`` when synthesizing.
CY101_FRAMES = {"look": 2, "crush": 49, "grasp": 18, "hold": 12, "lift_slow": 43, "low_drop": 22, "poke": 33,
                "push": 53, "shake": 61, "tap": 24}

COLORS = {
    "red": (200, 30, 35), "green": (40, 160, 60), "blue": (35, 70, 200), "yellow": (230, 210, 40),
    "brown": (120, 75, 35), "pink": (240, 120, 170), "white": (240, 240, 235), "purple": (120, 45, 150),
    "orange": (240, 130, 25), "multicolored": (0, 0, 0),
}
#: material -> (base frequency Hz, decay s, noisiness 0..1); modes at ratios ``_RATIOS`` of the
#: base.
MATERIALS = {
    "metal": (2300.0, 0.30, 0.05), "aluminum": (1700.0, 0.18, 0.10), "plastic": (850.0, 0.07, 0.25),
    "wood": (480.0, 0.05, 0.30), "paper": (2600.0, 0.025, 0.90), "cardboard": (380.0, 0.035, 0.70),
    "styrofoam": (260.0, 0.02, 0.80), "foam": (150.0, 0.015, 0.60), "rubber": (210.0, 0.03, 0.30),
    "wicker": (1200.0, 0.03, 0.95),
}
_RATIOS = np.array([1.0, 2.32, 4.25, 6.63])
BACKGROUND = np.array([150.0, 140.0, 125.0])
ARM_COLOR = np.array([60.0, 60.0, 70.0])


def stable_rng(*parts: object) -> np.random.Generator:
    """A generator seeded from names and numbers, the same in every process."""
    return np.random.default_rng(zlib.crc32("\x1f".join(map(str, parts)).encode()))


@dataclass(frozen=True)
class ObjectLatent:
    """Physical stand-ins for an object's property values."""

    name: str
    colors: np.ndarray  # (k, 3) stripes, top to bottom
    radius: float  # half-width as a fraction of the frame width
    aspect: float  # height / width
    shape: str  # round, box, cylinder, cone
    alpha: float  # opacity
    shiny: bool
    mass: float  # kg-ish
    stiffness: float  # 0 (squishy) .. 1 (rigid)
    brittle: bool
    material: str
    full: bool


def object_latent(info: ObjectInfo, seed: int = 0) -> ObjectLatent:
    """Map an object's catalog properties to latent physics (with a little per-object jitter)."""
    rng = stable_rng("latent", seed, info.name)
    p = info.properties
    named = [c for c in p.get("Color", ()) if c != "multicolored"]
    if named:
        colors = np.array([COLORS[c] for c in named], float)
    else:  # unknown or only "multicolored": muted random hues (the colour cannot be named from them)
        colors = rng.uniform(90, 170, size=(3 if "multicolored" in p.get("Color", ()) else 1, 3))
    if "multicolored" in p.get("Color", ()) and len(colors) < 3:
        colors = np.concatenate([colors, rng.uniform(40, 220, size=(3 - len(colors), 3))])
    colors = np.clip(colors + rng.normal(0, 6, colors.shape), 0, 255)
    size = set(p.get("Size", ()))
    radius = 0.17 if size & {"small"} else 0.30 if size & {"large", "big"} else 0.22
    aspect = 1.0
    if "tall" in size:
        aspect = 1.9
    elif "short" in size:
        aspect = 0.75
    if "wide" in size:
        radius, aspect = radius * 1.2, aspect * 0.7
    shapes = set(p.get("Shape", ()))
    shape = ("round" if "round" in shapes and "cylindrical" not in shapes else "cone" if "cone" in shapes
             else "cylinder" if "cylindrical" in shapes else "box")
    if shape == "cylinder":
        aspect = max(aspect, 1.25)
    transp = set(p.get("Transparency", ()))
    alpha = 0.35 if transp & {"transparent", "see-through"} else 0.6 if "translucent" in transp else 1.0
    weight = p.get("Weight", ())
    mass = 1.0 if "heavy" in weight else 0.15 if "light" in weight else 0.45
    cues = [{"hard": 0.95, "soft": 0.35, "squishy": 0.12}[h] for h in p.get("Hardness", ())]
    cues += [{"rigid": 0.95, "deformable": 0.25, "brittle": 0.85}[d] for d in p.get("Deformability", ())]
    stiffness = float(np.mean(cues)) if cues else 0.6
    mats = [m for m in p.get("Material", ()) if m in MATERIALS]
    material = mats[0] if mats else "plastic"
    return ObjectLatent(
        name=info.name, colors=colors, radius=radius * rng.uniform(0.93, 1.07), aspect=aspect,
        shape=shape, alpha=alpha, shiny="shiny" in p.get("Reflection", ()),
        mass=mass * rng.uniform(0.9, 1.1), stiffness=float(np.clip(stiffness + rng.normal(0, 0.03), 0.05, 1.0)),
        brittle="brittle" in p.get("Deformability", ()), material=material,
        full="full" in p.get("Object_state", ()),
    )


def trial_frames(behavior: str, time_scale: float, rng: np.random.Generator) -> int:
    """Frame count of one trial: the behavior's CY101 average, scaled, +-12%, at least 2."""
    base = CY101_FRAMES[behavior] * time_scale
    return max(2, int(round(base * rng.uniform(0.88, 1.12))))


def _motion(behavior: str, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Object offset (dx, dy as frame fractions, up negative) and arm reach 0..1 over normalised
    time ``u``."""
    zero = np.zeros_like(u)
    reach = np.clip(np.sin(np.pi * np.clip(u, 0, 1)) * 1.6, 0, 1)
    if behavior == "look":
        return zero, zero, zero
    lift = np.clip((u - 0.3) / 0.5, 0, 1)
    if behavior == "lift_slow":
        return zero, -0.25 * lift, np.maximum(reach, (u > 0.25) * 1.0)
    if behavior == "hold":
        return zero, -0.12 * np.clip(u / 0.3, 0, 1), np.ones_like(u)
    if behavior == "shake":
        return 0.08 * np.sin(2 * np.pi * 4 * u) * (u > 0.2), -0.15 * (u > 0.15), np.ones_like(u)
    if behavior == "low_drop":
        up = -0.12 * np.clip(u / 0.3, 0, 1)
        return zero, np.where(u < 0.6, up, -0.12 * np.clip(1 - (u - 0.6) / 0.08, 0, 1)), (u < 0.6) * 1.0
    if behavior == "push":
        return 0.25 * np.clip((u - 0.3) / 0.4, 0, 1), zero, reach
    return zero, zero, reach  # crush, poke, tap, grasp: the arm comes down, the object stays put


def render_frames(obj: ObjectLatent, behavior: str, n_frames: int, width: int, height: int,
                  rng: np.random.Generator) -> np.ndarray:
    """``(n_frames, height, width, 3)`` uint8 of the robot acting on ``obj``."""
    u = (np.arange(n_frames) + 0.5) / n_frames
    dx, dy, reach = _motion(behavior, u)
    yy = (np.arange(height)[:, None] + 0.5) / height
    xx = (np.arange(width)[None, :] + 0.5) / width
    rw = obj.radius * rng.uniform(0.97, 1.03)
    rh = rw * obj.aspect * width / height
    rh = min(rh, 0.33)
    cx = 0.5 + rng.uniform(-0.05, 0.05) + dx[:, None, None]
    base_y = 0.92 - rh
    cy = base_y + rng.uniform(-0.02, 0.02) + dy[:, None, None]
    X = (xx[None] - cx) / rw  # (F, H, W) in object units
    Y = (yy[None] - cy) / rh
    if obj.shape == "round":
        mask = X ** 2 + Y ** 2 <= 1
    elif obj.shape == "cone":
        mask = (np.abs(Y) <= 1) & (np.abs(X) <= (Y + 1) / 2)
    elif obj.shape == "cylinder":
        mask = (np.abs(X) <= 1) & (np.abs(Y) <= 1) & ((np.abs(Y) < 0.85) | (X ** 2 + ((np.abs(Y) - 0.85) / 0.15) ** 2
                                                                         <= 1))
    else:
        mask = (np.abs(X) <= 1) & (np.abs(Y) <= 1)
    k = len(obj.colors)
    band = np.clip(((Y + 1) / 2 * k).astype(int), 0, k - 1)
    color = obj.colors[band] * (1.0 - 0.12 * X[..., None])  # a little shading across the object
    gain = rng.uniform(0.88, 1.12)
    bg = BACKGROUND * (0.85 + 0.3 * yy[..., None]) * np.ones((1, 1, width, 1))
    img = np.broadcast_to(bg, (n_frames, height, width, 3)).copy()
    m = mask[..., None]
    img = np.where(m, obj.alpha * color + (1 - obj.alpha) * img, img)
    if obj.shiny:
        hl = ((X + 0.4) ** 2 + (Y + 0.5) ** 2 < 0.06)[..., None] & m
        img = np.where(hl, 0.35 * img + 0.65 * 255, img)
    arm_bottom = (cy - rh)[:, 0, 0] * reach  # the arm's tip reaches the object's top when reach == 1
    arm = (np.abs(xx[None] - cx) < 0.06) & (yy[None] < arm_bottom[:, None, None])
    img = np.where(arm[..., None], ARM_COLOR, img)
    img = img * gain + rng.normal(0, 4, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _impact(obj: ObjectLatent, n: int, rate: int, strength: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` samples of an impact ringing with the object's material, damped by softness."""
    f0, decay, noisy = MATERIALS[obj.material]
    t = np.arange(n) / rate
    soft = obj.stiffness
    freqs = f0 * _RATIOS * rng.uniform(0.97, 1.03, len(_RATIOS))
    freqs = freqs[freqs < rate / 2.2]
    amps = (0.55 + 0.45 * soft) ** (np.arange(len(freqs)) * 2.0)  # soft objects lose the high modes
    taus = decay * (0.25 + 0.75 * soft) / (1 + 0.3 * np.arange(len(freqs)))
    tone = (amps[:, None] * np.sin(2 * np.pi * freqs[:, None] * t + rng.uniform(0, 2 * np.pi, (len(freqs), 1)))
            * np.exp(-t / taus[:, None])).sum(0)
    burst = rng.normal(0, 1, n) * np.exp(-t / (0.004 + 0.01 * (1 - soft)))
    if soft < 0.5:  # soft: low-pass the burst (a thud, not a click)
        burst = np.convolve(burst, np.ones(9) / 9, mode="same")
    sig = (1 - noisy) * tone + noisy * burst
    return strength * (0.25 + 0.75 * soft) * sig / (np.abs(sig).max() + 1e-9)


def _band_noise(n: int, rate: int, centre: float, rng: np.random.Generator) -> np.ndarray:
    """White noise band-passed around ``centre`` Hz (FFT mask)."""
    spec = np.fft.rfft(rng.normal(0, 1, n))
    f = np.fft.rfftfreq(n, 1 / rate)
    spec *= np.exp(-0.5 * (np.log((f + 1) / centre) / 0.35) ** 2)
    out = np.fft.irfft(spec, n)
    return out / (np.abs(out).max() + 1e-9)


def _add(dst: np.ndarray, at: int, sig: np.ndarray) -> None:
    at = max(0, min(at, len(dst) - 1))
    m = min(len(sig), len(dst) - at)
    dst[at:at + m] += sig[:m]


def render_audio(obj: ObjectLatent, behavior: str, duration: float, rate: int,
                 rng: np.random.Generator) -> np.ndarray:
    """Mono float32 waveform in [-1, 1] of ``duration`` seconds at ``rate`` Hz."""
    n = max(16, int(round(duration * rate)))
    t = np.arange(n) / rate
    hum = 0.012 * (np.sin(2 * np.pi * 118 * t) + 0.5 * np.sin(2 * np.pi * 236 * t + 0.3))
    y = hum * (0.6 + 0.4 * np.sin(np.pi * np.clip(t / duration, 0, 1))) + rng.normal(0, 0.003, n)
    ring = int(min(0.45, duration * 0.5) * rate)
    jitter = rng.uniform(-0.03, 0.03)
    at = {"tap": 0.45, "poke": 0.5, "low_drop": 0.62, "crush": 0.35, "grasp": 0.5, "hold": 0.2,
          "lift_slow": 0.2, "push": 0.3, "shake": 0.15}
    strength = {"tap": 0.8, "poke": 0.5, "low_drop": 0.45 + 0.45 * min(obj.mass, 1.2), "crush": 0.35,
                "grasp": 0.2, "hold": 0.12, "lift_slow": 0.12, "push": 0.15, "shake": 0.1}
    if behavior in at:
        _add(y, int((at[behavior] + jitter) * n), _impact(obj, ring, rate, strength[behavior], rng))
    if behavior == "crush":
        i0, i1 = int(0.4 * n), int(0.8 * n)
        if obj.brittle:  # cracks
            _add(y, int((0.55 + jitter) * n), 0.7 * _band_noise(int(0.05 * rate) + 1, rate, 3000, rng))
        elif obj.stiffness < 0.5:  # a soft squish
            _add(y, i0, 0.08 * _band_noise(i1 - i0, rate, 300, rng) * np.hanning(i1 - i0))
    if behavior == "push":
        i0, i1 = int(0.3 * n), int(0.7 * n)
        f0 = MATERIALS[obj.material][0]
        _add(y, i0, (0.05 + 0.08 * obj.mass) * _band_noise(i1 - i0, rate, f0, rng) * np.hanning(i1 - i0))
    if behavior == "shake" and obj.full:  # contents rattling: many short clicks
        i0, i1 = int(0.2 * n), int(0.85 * n)
        clicks = np.zeros(i1 - i0)
        pos = rng.integers(0, len(clicks), size=max(4, int(60 * duration)))
        clicks[pos] = rng.uniform(0.3, 1.0, len(pos)) * rng.choice([-1, 1], len(pos))
        kernel = np.exp(-np.arange(int(0.003 * rate) + 1) / (0.0008 * rate)) * np.sin(
            2 * np.pi * 3500 * np.arange(int(0.003 * rate) + 1) / rate)
        _add(y, i0, 0.35 * np.convolve(clicks, kernel, mode="same"))
    return np.clip(y, -1, 1).astype(np.float32)


#: resting joint torques of the 7-DOF arm (Nm) and the joints an object's weight loads.
_REST = np.array([0.2, -14.0, 0.5, 6.5, 0.1, 0.6, 0.05])
_LOAD = np.array([0.0, -9.0, 0.0, 4.0, 0.0, 0.8, 0.0])
_NOISE = np.array([0.08, 0.15, 0.08, 0.1, 0.03, 0.03, 0.01])


def render_torques(obj: ObjectLatent, behavior: str, duration: float, rate: int,
                   rng: np.random.Generator) -> np.ndarray:
    """``(samples, 8)`` float64: timestamp (s) then 7 joint torques at ``rate`` Hz."""
    n = max(4, int(round(duration * rate)))
    u = (np.arange(n) + 0.5) / n
    _, _, reach = _motion(behavior, u)
    tau = _REST + rng.normal(0, 0.3, 7) * np.array([1, 1, 1, 1, 0.2, 0.2, 0.05])  # per-trial pose offset
    tau = np.broadcast_to(tau, (n, 7)).copy()
    tau[:, 1] += -2.0 * reach  # reaching, the same for every object
    tau[:, 3] += 1.0 * reach
    mass = obj.mass * rng.uniform(0.95, 1.05)
    held = {"lift_slow": np.clip((u - 0.3) / 0.1, 0, 1), "hold": np.clip(u / 0.15, 0, 1) * (u < 0.92),
            "shake": (u > 0.12) * (u < 0.9) * 1.0, "low_drop": np.clip(u / 0.15, 0, 1) * (u < 0.6)}
    if behavior in held:
        tau += mass * held[behavior][:, None] * _LOAD
    if behavior == "shake":
        osc = np.sin(2 * np.pi * 4 * duration * u) * (u > 0.2) * (u < 0.85)
        tau[:, 4] += 1.5 * mass * osc
        tau[:, 5] += 0.8 * mass * osc
        if obj.full:
            tau[:, 5] += 0.25 * rng.normal(0, 1, n) * (u > 0.2) * (u < 0.85)
    if behavior == "push":
        tau[:, 0] += (0.4 + 3.0 * mass) * np.clip((u - 0.3) / 0.05, 0, 1) * (u < 0.7)
    contact = {"crush": 0.35, "poke": 0.45, "tap": 0.45, "grasp": 0.4}
    if behavior in contact:
        s = obj.stiffness
        c = contact[behavior]
        pen = np.clip((u - c) / 0.3, 0, 1) * (u < c + 0.45)  # pressing deeper over time
        if behavior == "crush":
            force = 12 * (1 - np.exp(-pen * (0.5 + 6 * s))) * (0.25 + 0.75 * s)
            if obj.brittle:
                force = np.where(pen > 0.55, force * 0.3, force)  # it breaks
            tau[:, 1] += -force
            tau[:, 3] += 0.5 * force
        elif behavior == "grasp":
            tau[:, 6] += 0.6 * s * np.clip((u - c) / 0.1, 0, 1)
            tau[:, 5] += 0.4 * s * np.clip((u - c) / 0.1, 0, 1)
        else:  # poke, tap: a short push back, sharper for stiff objects
            width = 0.02 + 0.08 * (1 - s)
            bump = np.exp(-0.5 * ((u - c) / width) ** 2) * (1 + 3 * s)
            tau[:, 2 if behavior == "poke" else 3] += bump * (1.2 if behavior == "poke" else 0.8)
    tau += rng.normal(0, 1, (n, 7)) * _NOISE
    stamps = 1.35e9 + rng.uniform(0, 1e6) + np.arange(n) / rate + rng.normal(0, 2e-5, n)
    return np.column_stack([stamps, tau])
