"""The guidance orders the comparison runs: named selections of the one registry, :data:`fmus.guidance.law.ORDERS`.

The registry (order name -> strategy class) lives with the guidance law, which the Guidance FMU
builds from its ``order`` parameter; nothing here restates it.
"""
from __future__ import annotations

from fmus.guidance.law import ORDERS

#: Orders beyond the report (its tables have no row for them): flown with ``run --set guidance.order=...``.
BEYOND_THE_REPORT: tuple[str, ...] = ("first_pulse_plus",)
#: The report's methods, in the registry's order: what ``compare`` runs by default.
REPORT_ORDERS: tuple[str, ...] = tuple(o for o in ORDERS if o not in BEYOND_THE_REPORT)
#: Orders of Table 8.2 only (chapter 8 multipliers, fmus/guidance/chapter8_law.py): not in Table 7.1 and
#: Figs. 7.4-7.11 (they coincide with first / first_pulse), in Table 8.2 and Figs. 8.4-8.6. Each update
#: costs ~10-60 times one of chapter 5, so they are started first.
CHAPTER_8_ORDERS: tuple[str, ...] = tuple(o for o in ("first_pulse_ch8", "first_ch8") if o in ORDERS)
#: The closed-loop orders of chapter 7 (Table 7.1 and Figs. 7.4-7.11).
CHAPTER_7_ORDERS: tuple[str, ...] = tuple(o for o in REPORT_ORDERS if o not in CHAPTER_8_ORDERS)
