"""The Foxglove layout of a scenario: a 3D scene of every vehicle (markers, /tf frames, the
reference; live: /live/scene) and plots of positions and thrust (live: the errors), written
beside each run's log; one layout for the MCAP and the live view.

Plots name topics per vehicle, so the layout is generated for the scenario's agents; above
PLOTTED vehicles the plots show the first PLOTTED (the 3D scene always shows all of them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from formation_core.scenario import Scenario
from formation_ros import topics

LIVE_SCENE, LIVE_METRICS = '/live/scene', '/live/metrics'
"""the live view's channels (formation_tools.live_node)"""
LAYOUT_FILE = 'foxglove_layout.json'
"""the layout's name in a run directory"""
PLOTTED = 12
"""most vehicles one plot draws a line for"""


def _plot(title: str, scenario: Scenario, topic: str, field: str) -> dict[str, Any]:
    shown = scenario.agents[:PLOTTED]
    more = len(scenario.agents) - len(shown)
    return {'title': title + (f' (first {PLOTTED} of {len(scenario.agents)})' if more else ''),
            'paths': [{'value': f'{topics.vehicle_topic(a, topic)}.{field}', 'enabled': True,
                       'timestampMethod': 'headerStamp', 'label': a} for a in shown],
            'showLegend': len(shown) > 1, 'legendDisplay': 'floating', 'xAxisVal': 'timestamp'}


def _rotor_plot(scenario: Scenario) -> dict[str, Any]:
    """The rotor speeds of the first vehicles (all four rotors of each: at most PLOTTED lines)."""
    shown = scenario.agents[:max(1, PLOTTED // 4)]
    return {'title': f'rotor speeds [rad/s] of {", ".join(shown)}',
            'paths': [{'value': f'{topics.vehicle_topic(a, topics.MOTORS)}.velocity[{i}]', 'enabled': True,
                       'timestampMethod': 'headerStamp', 'label': f'{a} rotor {i + 1}'}
                      for a in shown for i in range(4)],
            'showLegend': True, 'legendDisplay': 'floating', 'xAxisVal': 'timestamp'}


def layout(scenario: Scenario) -> dict[str, Any]:
    """The layout (Foxglove's JSON) for ``scenario``; with a plot of the rotor speeds where
    its vehicle model has rotors."""
    extent = max(4.0, 3.0 * float(abs(scenario.offsets).max(initial=0.0)))
    scene = {
        'followTf': 'world',
        'scene': {'enableStats': False, 'transforms': {'showLabel': scenario.n_agents <= PLOTTED,
                                                       'axisScale': 0.3}},
        'cameraState': {'distance': 2.5 * extent, 'perspective': True, 'phi': 55, 'thetaOffset': 45,
                        'targetOffset': [0, 0, 0.5], 'target': [0, 0, 0], 'fovy': 45, 'near': 0.01,
                        'far': 1000},
        'topics': {topics.MARKERS: {'visible': True}, LIVE_SCENE: {'visible': True},
                   topics.REFERENCE: {'visible': True, 'type': 'arrow', 'axisScale': 0.3}},
        'layers': {'grid': {'layerId': 'foxglove.Grid', 'visible': True, 'frameId': 'world',
                            'size': 2 * round(extent), 'divisions': 2 * round(extent), 'lineWidth': 1}},
    }
    rotors = scenario.vehicle.has_rotors
    thrust: Any = {'direction': 'row', 'first': 'Plot!thrust', 'second': 'Plot!rotors'} if rotors \
        else 'Plot!thrust'
    return {
        'configById': {
            '3D!formation': scene,
            **({'Plot!rotors': _rotor_plot(scenario)} if rotors else {}),
            'Plot!x': _plot('x of every vehicle [m]', scenario, topics.ODOM, 'pose.pose.position.x'),
            'Plot!y': _plot('y of every vehicle [m]', scenario, topics.ODOM, 'pose.pose.position.y'),
            'Plot!thrust': _plot('collective thrust [N]', scenario, topics.CMD, 'wrench.force.z'),
            'Plot!live': {'title': 'live: formation and centroid error [m] (formation fly --live)',
                          'paths': [{'value': f'{LIVE_METRICS}.{key}', 'enabled': True,
                                     'timestampMethod': 'receiveTime', 'label': key}
                                    for key in ('formation_error', 'centroid_error')],
                          'showLegend': True, 'legendDisplay': 'floating', 'xAxisVal': 'timestamp'},
            'RawMessages!events': {'topicPath': topics.EVENTS, 'expansion': 'all'},
        },
        'globalVariables': {}, 'userNodes': {}, 'playbackConfig': {'speed': 1},
        'layout': {'direction': 'row', 'first': '3D!formation', 'splitPercentage': 60,
                   'second': {'direction': 'column', 'splitPercentage': 33, 'first': 'Plot!x',
                              'second': {'direction': 'column', 'splitPercentage': 50, 'first': 'Plot!y',
                                         'second': {'direction': 'column', 'splitPercentage': 50,
                                                    'first': thrust,
                                                    'second': {'direction': 'row', 'first': 'Plot!live',
                                                               'second': 'RawMessages!events'}}}}},
    }


def write_layout(scenario: Scenario, run_dir: Path) -> Path:
    """Write the scenario's layout into ``run_dir``; its path."""
    path = run_dir / LAYOUT_FILE
    path.write_text(json.dumps(layout(scenario), indent=1) + '\n')
    return path
