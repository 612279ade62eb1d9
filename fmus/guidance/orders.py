"""The registry of the guidance orders: :data:`ORDERS` (name -> strategy class).

The one list of the orders the guidance offers (the Guidance FMU's ``order``
parameter, :class:`fmus.guidance.law.GuidanceLaw`, the comparison). Every strategy
module imports :mod:`fmus.guidance.strategy`, never this registry or the law, so
there is no import cycle: law -> orders -> {strategy, first_order, chapter8_law,
experimental} -> strategy.
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

from fmus.guidance.chapter8_law import FirstOrderCh8Strategy, FirstPulseCh8Strategy
from fmus.guidance.experimental import FirstPulsePlusStrategy
from fmus.guidance.first_order import FirstOrderStrategy, FirstPulseBodyStrategy, FirstPulseStrategy
from fmus.guidance.strategy import ZerothOrderStrategy

__all__ = ["ORDERS", "PLANNED_ORDERS"]

#: Implemented orders: name -> strategy class (constructed without arguments). The chapter 5-7
#: orders, the chapter 8 (Euler-Lagrange, Table 8.2) ones and the second-order extension of
#: :mod:`fmus.guidance.experimental` (not the report's method).
ORDERS: Mapping[str, type] = MappingProxyType({
    "zeroth": ZerothOrderStrategy,
    "first": FirstOrderStrategy, "first_pulse": FirstPulseStrategy, "first_pulse_body": FirstPulseBodyStrategy,
    "first_ch8": FirstOrderCh8Strategy, "first_pulse_ch8": FirstPulseCh8Strategy,
    "first_pulse_plus": FirstPulsePlusStrategy,
})

#: Orders that are planned but not implemented yet.
PLANNED_ORDERS: tuple[str, ...] = ()
