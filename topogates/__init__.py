"""topogates: the data-induced carrier and the persistent bottleneck readout.

Implementation of the algorithm of "Topological Necessities: Mechanism-Invariant
Strategic Subgoals for Cross-Embodiment Goal-Conditioned Control" (paper in
``../shared/paper``): rectitude η and the transport-weighted metric d_η
(``def:eta``, ``def:deta``), the kNN carrier with the dual edge filter
(``def:graph``, ``lem:filter``), the multi-source Dijkstra radial coordinate
(``def:radial``), shell measures and detrending (``def:shell``, ``def:detrend``),
1D sublevel persistence and the kneedle elbow (``def:persist``, ``lem:elbow``),
and the gate readout of Algorithm ``alg:discovery`` lines 1-5.

The package never imports the verification harness (``theorems/``, ``audits/``)
and no discovery function takes a maze map.

Importing the package pins the floating-point kernel environment first
(:func:`topogates.numerics.configure`, before anything can import torch), so every entry
point -- ``verify.py``, pytest, the benchmarks, worker processes -- trains under the same
numerics; ``topogates.numerics`` says what is pinned and why.
"""
from topogates.numerics import configure as _configure_numerics

_configure_numerics()

from topogates.metric import rectitude, transport_weights, d_eta
from topogates.carrier import Carrier, FilterStats, build_carrier, radial_coordinate
from topogates.persistence import Bar, sublevel_persistence, prominence, kneedle_elbow
from topogates.ellipsoid import mvee, mvee_volume
from topogates.shells import shell_edges, shell_measure, shell_profile, detrend
from topogates.jschannel import js_channel
from topogates.gates import Gate, GateReadout, TrivialZones, discover_gates
from topogates.hierarchy import discover_hierarchy

__all__ = [
    "rectitude", "transport_weights", "d_eta",
    "Carrier", "FilterStats", "build_carrier", "radial_coordinate",
    "Bar", "sublevel_persistence", "prominence", "kneedle_elbow",
    "shell_edges", "shell_measure", "shell_profile", "detrend", "mvee", "mvee_volume",
    "js_channel",
    "Gate", "GateReadout", "TrivialZones", "discover_gates", "discover_hierarchy",
]
