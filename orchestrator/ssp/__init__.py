"""SSP 1.0 scenarios: reading, validation against the schemas and the FMUs, units, archives.

This package knows no master: it turns ``.ssd``/``.ssv``/``.ssp`` files and the FMUs they
name into a checked :class:`SystemStructure`; vendor annotations (e.g. the master settings
of :mod:`orchestrator.master.settings`) are kept for whoever interprets them.

Modules
-------
``errors``      :class:`SSPError` (one line naming the file and the element)
``model``       the frozen data: :class:`Unit`, :class:`Connector`, :class:`ParameterValue`,
                :class:`Component`, :class:`Connection`, :class:`Annotation`, :class:`SystemStructure`
``xmlio``       safe XML parsing (no DOCTYPE, no entities, no network), schema validation
``units``       SSD/SSV units, an FMU's UnitDefinitions, conversions
``parameters``  ``.ssv`` parameter sets, typing of values, overrides
``ssd``         :func:`read_ssd`: the supported subset of SSP 1.0
``resolve``     locating the FMUs, checking the SSD against their model descriptions
``archive``     :func:`safe_extract`, :func:`read_scenario`, :func:`pack_ssp`, :func:`pack_all`

What is read
------------
An ``.ssd`` file (or the ``SystemStructure.ssd`` of an ``.ssp`` archive) with
one ``System`` of FMU ``Component`` elements, their ``Connectors`` (types and
units), ``Connections`` between components, ``ParameterBindings`` (``.ssv``
files next to the SSD, or inline ``ParameterValues``) on components or on the
system (hierarchical names ``component.variable``, optional ``prefix``), the
``Units``, the ``DefaultExperiment`` and vendor ``Annotations``. Everything else
that changes the meaning of the system (nested systems, signal dictionaries,
system connectors, parameter mappings, connection transformations,
Model-Exchange components, Enumeration/Binary values) is rejected with
:class:`SSPError`; purely graphical elements are ignored.

Deviation from SSP 1.0 (deliberate): a bound parameter whose name matches no
variable of its component is an error (SSP says "ignored"), so that a typo in
a scenario cannot pass silently.

Safety
------
XML is parsed with entity resolution, DTD loading and network access off, and
documents with a DOCTYPE are refused. Archives are unpacked by
:func:`safe_extract`, which refuses absolute paths, ``..``, links, and more
than a size or entry limit.
"""
from orchestrator.ssp.archive import (MAX_ENTRIES, MAX_UNPACKED_BYTES, SSD_IN_ARCHIVE, SSP_DIR, pack_all, pack_ssp,
                                      read_scenario, safe_extract)
from orchestrator.ssp.errors import SSPError
from orchestrator.ssp.model import (Annotation, Component, Connection, Connector, ParameterValue, SystemStructure,
                                    Unit)
from orchestrator.ssp.parameters import check_overrides, effective_parameters, read_ssv
from orchestrator.ssp.resolve import (REPO_ROOT, builtin_scenario, check_against_fmus, convert_parameter,
                                      default_build_dir, default_fmu_dirs, locate_fmus, read_model_descriptions)
from orchestrator.ssp.ssd import FMU_MIME, SSV_MIME, read_ssd
from orchestrator.ssp.units import fmu_units, unit_conversion
from orchestrator.ssp.xmlio import NS, load_schema, parse_fragment, parse_xml, refuse_doctype, secure_parser

__all__ = ["Annotation", "Component", "Connection", "Connector", "FMU_MIME", "MAX_ENTRIES", "MAX_UNPACKED_BYTES",
           "NS", "ParameterValue", "REPO_ROOT", "builtin_scenario", "default_build_dir", "SSD_IN_ARCHIVE", "SSPError", "SSP_DIR", "SSV_MIME", "SystemStructure",
           "Unit", "check_against_fmus", "check_overrides", "convert_parameter", "default_fmu_dirs", "effective_parameters", "fmu_units",
           "load_schema", "locate_fmus", "pack_all", "pack_ssp", "parse_fragment", "parse_xml", "read_model_descriptions",
           "read_scenario", "read_ssd", "read_ssv", "refuse_doctype", "safe_extract", "secure_parser",
           "unit_conversion"]
