"""
Whether the controller may command motion: its lifecycle state, ``enable``, the emergency stop.

``MotionGate`` holds the three inputs and says, per range, what the node sends: the law's
command (active, enabled, no emergency stop), a zero twist (active but held: ``enable``
false or ``emergency_stop`` true) or nothing (not active: a managed node that is not in its
``active`` state commands nothing). Each change of an input says whether it started a hold
(``HOLD``: the robot is to be stopped now, and z reset) or ended one (``RELEASE``: the law
restarts from the next range received, z re-initialised by the ``z_init`` rule: the robot
may have been moved while it stood). No clock: pure rules, tested without rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass
import enum

ACTIVE = 'active'


class Change(enum.Enum):
    """What one input's new value did to the gate."""

    NONE = 'none'        # the gate commands as before (or holds as before)
    HOLD = 'hold'        # it commanded, it no longer does: stop now, reset z
    RELEASE = 'release'  # it commands again: the law restarts from the next range


class Verdict(enum.Enum):
    """What the node sends for one range."""

    COMMAND = 'command'  # the law's command
    ZERO = 'zero'        # a zero twist: held by enable or the emergency stop
    NOTHING = 'nothing'  # not active (lifecycle): no command at all


@dataclass
class MotionGate:
    """
    The three inputs that decide whether the law's commands go out.

    Parameters
    ----------
    lifecycle : str
        The node's lifecycle state label (``active``, ``inactive``, ...); an unmanaged
        controller (the offline tools) is ``active``.
    enabled : bool
        The last ``enable`` value (true until one says otherwise).
    emergency_stop : bool
        The last ``emergency_stop`` value (false until one says otherwise).

    """

    lifecycle: str = ACTIVE
    enabled: bool = True
    emergency_stop: bool = False

    @property
    def active(self) -> bool:
        """Tell whether the lifecycle state lets the node command at all."""
        return self.lifecycle == ACTIVE

    @property
    def held(self) -> bool:
        """Tell whether ``enable`` or the emergency stop holds the robot stopped."""
        return not self.enabled or self.emergency_stop

    @property
    def commanding(self) -> bool:
        """Tell whether the law's commands go out."""
        return self.active and not self.held

    def verdict(self) -> Verdict:
        """Return what the node sends for a range now."""
        if not self.active:
            return Verdict.NOTHING
        return Verdict.ZERO if self.held else Verdict.COMMAND

    def set_lifecycle(self, label: str) -> Change:
        """Take the node's new lifecycle state label."""
        return self._change(lifecycle=label)

    def set_enabled(self, value: bool) -> Change:
        """Take an ``enable`` message."""
        return self._change(enabled=bool(value))

    def set_emergency_stop(self, value: bool) -> Change:
        """Take an ``emergency_stop`` message."""
        return self._change(emergency_stop=bool(value))

    def _change(self, **values: object) -> Change:
        before = self.commanding
        for name, value in values.items():
            setattr(self, name, value)
        after = self.commanding
        if before == after:
            return Change.NONE
        return Change.RELEASE if after else Change.HOLD
