"""The emulated person at the arm, and how each drive is mounted on its joint (pure, time in).

**Mounting** (``emulator.mounting``, per joint): the emulated truth the daemon's calibration
(``drives.calibration``) must match. A drive mounted with sign ``s``, ratio ``n`` and its own
zero at joint angle ``z`` reads ``p = s·n·(q − z)`` and puts ``τ_joint = s·n·τ_drive`` on the
joint. The default is the identity (the drive reads the joint).

**Passive support** (``emulator.support``): a wearer, or an operator holding the arm, modelled
per joint as a hand of limited strength: it carries ``gravity_fraction`` of the arm's true
weight and holds the joint at a pose with a spring and a damper,

    τ_s = w · sat(g·G(q) + K·(q_hold − q) − D·q̇, ±torque_limit_nm)

with grip ``w`` in [0, 1]. It lets a joint go (``w`` ramps to 0 over ``release_s``) once that
joint's drive has put more than ``release_torque_nm`` on it since its power stage came on (the
wearer relaxes as the exoskeleton takes over; a drive enabled at zero torque, as ``exohil
monitor`` does, leaves the arm in the person's hand), and catches it where it is when the
power stage goes off again. A hand motion (:meth:`PassiveSupport.move`, ``exohil fault ...
hand``) moves the held pose along a minimum-jerk path: the operator moving the arm by hand
for a sign check.
"""

from dataclasses import dataclass, field

from exohil.config_loader import check_all_non_negative, check_non_negative, check_positive
from exohil.errors import ConfigError

Pair = tuple[float, float]


@dataclass(frozen=True, slots=True)
class DriveMounting:
    """How one emulated drive sits on its joint (the truth a calibration must find).

    Attributes:
        sign: +1: the drive counts with the joint; -1: mirrored.
        zero_rad: Joint angle at which the drive reads 0 after power-on (its stored zero).
        gear_ratio: Drive turns per joint turn.
    """

    sign: int = 1
    zero_rad: float = 0.0
    gear_ratio: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.sign, bool) or self.sign not in (1, -1):
            raise ConfigError("sign", f"must be 1 or -1, got {self.sign!r}")
        check_positive("gear_ratio", self.gear_ratio)

    def drive_position_rad(self, joint_rad: float) -> float:
        """``p = s·n·(q − z)``."""
        return self.sign * self.gear_ratio * (joint_rad - self.zero_rad)

    def drive_velocity_rad_s(self, joint_rad_s: float) -> float:
        """``ṗ = s·n·q̇``."""
        return self.sign * self.gear_ratio * joint_rad_s

    def joint_torque_nm(self, drive_nm: float) -> float:
        """``τ_joint = s·n·τ_drive``."""
        return self.sign * self.gear_ratio * drive_nm


@dataclass(frozen=True, slots=True)
class SupportParams:
    """The ``emulator.support`` section: the person holding the arm.

    Attributes:
        enabled: Model the person (off: nothing holds an undriven arm but its brakes).
        gravity_fraction: Share of the arm's true weight the person carries (1: all).
        stiffness_nm_per_rad: Per joint, how firmly the pose is held, N·m/rad.
        damping_nm_s_per_rad: Per joint, damping of the hold, N·m·s/rad.
        torque_limit_nm: Per joint, the most the hand can give, N·m.
        release_torque_nm: A joint is let go once its drive has applied more than this since
            its power stage came on, N·m.
        release_s: How long letting go takes (grip ramps from 1 to 0), s.
    """

    enabled: bool = False
    gravity_fraction: float = 1.0
    stiffness_nm_per_rad: Pair = (20.0, 8.0)
    damping_nm_s_per_rad: Pair = (4.0, 1.5)
    torque_limit_nm: Pair = (30.0, 15.0)
    release_torque_nm: float = 0.5
    release_s: float = 0.1

    def __post_init__(self) -> None:
        if not 0.0 <= self.gravity_fraction <= 1.5:
            raise ConfigError(
                "gravity_fraction", f"must be in [0, 1.5], got {self.gravity_fraction}"
            )
        check_all_non_negative("stiffness_nm_per_rad", self.stiffness_nm_per_rad)
        check_all_non_negative("damping_nm_s_per_rad", self.damping_nm_s_per_rad)
        check_all_non_negative("torque_limit_nm", self.torque_limit_nm)
        check_non_negative("release_torque_nm", self.release_torque_nm)
        check_positive("release_s", self.release_s)


@dataclass(slots=True)
class _Motion:
    start_s: float
    from_rad: float
    to_rad: float
    duration_s: float

    def at(self, t_s: float) -> float:
        """Minimum-jerk position at ``t_s``: ``x0 + Δ·(10u³ − 15u⁴ + 6u⁵)``, u = t / T."""
        u = min(1.0, max(0.0, (t_s - self.start_s) / self.duration_s))
        return self.from_rad + (self.to_rad - self.from_rad) * u**3 * (
            10.0 - 15.0 * u + 6.0 * u * u
        )


@dataclass(slots=True)
class _Grip:
    hold_rad: float
    grip: float = 1.0
    releasing_since_s: float | None = None
    powered: bool = False
    took_over: bool = False
    motion: _Motion | None = None


@dataclass
class PassiveSupport:
    """The person's two hands (mutable state; time and the arm's state passed in)."""

    params: SupportParams
    initial_rad: Pair
    _joints: list[_Grip] = field(init=False)

    def __post_init__(self) -> None:
        self._joints = [_Grip(q) for q in self.initial_rad]

    def holding(self, joint: int) -> bool:
        """Whether the hand has joint ``joint`` (grip above zero)."""
        return self.params.enabled and self._joints[joint].grip > 0.0

    def hold_rad(self, joint: int, t_s: float) -> float:
        """The pose the hand holds joint ``joint`` at, rad."""
        g = self._joints[joint]
        return g.hold_rad if g.motion is None else g.motion.at(t_s)

    def move(
        self, joint: int, delta_rad: float, duration_s: float, t_s: float, q_rad: float
    ) -> None:
        """Move joint ``joint`` by hand by ``delta_rad`` over ``duration_s`` from where it is
        (the hand takes hold of it first)."""
        g = self._joints[joint]
        g.grip, g.releasing_since_s, g.took_over = 1.0, None, False
        g.motion = _Motion(t_s, q_rad, q_rad + delta_rad, max(duration_s, 1e-3))
        g.hold_rad = q_rad + delta_rad

    def torques_nm(
        self,
        t_s: float,
        q_rad: Pair,
        w_rad_s: Pair,
        gravity_nm: Pair,
        powered: tuple[bool, bool],
        applied_nm: Pair,
    ) -> Pair:
        """The hands' torque on each joint at ``t_s`` (and their grip state advanced).

        Args:
            t_s: Time, s.
            q_rad: Joint angles.
            w_rad_s: Joint velocities.
            gravity_nm: The true arm's gravity torque G(q).
            powered: Per joint, whether its drive's power stage is on.
            applied_nm: Per joint, the torque its drive puts on the joint now.
        """
        p = self.params
        if not p.enabled:
            return (0.0, 0.0)
        out = [0.0, 0.0]
        for j, g in enumerate(self._joints):
            self._update_grip(j, g, t_s, q_rad[j], powered[j], applied_nm[j])
            if g.grip <= 0.0:
                continue
            if g.motion is not None and t_s >= g.motion.start_s + g.motion.duration_s:
                g.hold_rad, g.motion = g.motion.to_rad, None
            target = self.hold_rad(j, t_s)
            tau = (
                p.gravity_fraction * gravity_nm[j]
                + p.stiffness_nm_per_rad[j] * (target - q_rad[j])
                - p.damping_nm_s_per_rad[j] * w_rad_s[j]
            )
            limit = p.torque_limit_nm[j]
            out[j] = g.grip * max(-limit, min(limit, tau))
        return (out[0], out[1])

    def _update_grip(
        self, j: int, g: _Grip, t_s: float, q_rad: float, powered: bool, applied_nm: float
    ) -> None:
        p = self.params
        if not powered:
            if g.powered or g.grip < 1.0:
                # the power stage went off: the person catches the arm where it is
                g.hold_rad, g.motion = q_rad, None
            g.grip, g.releasing_since_s, g.took_over = 1.0, None, False
        elif not g.took_over and abs(applied_nm) > p.release_torque_nm and g.motion is None:
            g.took_over, g.releasing_since_s = True, t_s
        g.powered = powered
        if g.releasing_since_s is not None:
            g.grip = max(0.0, 1.0 - (t_s - g.releasing_since_s) / p.release_s)
