"""A Foxglove layout for the live view (``slq-mpc live-view --layout FILE``; import it in the
app with "Layouts", "Import from file"): a 3D panel in the world frame with the live view's
channels shown, and plots of tracking error, end-effector deviation and replanning rate."""
from __future__ import annotations

from pathlib import Path

from slq_mpc.ros.foxglove_bridge import require_foxglove

#: plot title -> (channel, [(field, label)])
PLOTS = {
    'tracking error [m]': ('plots/tracking', [('base_to_goal_m', 'base to goal'),
                                              ('base_to_plan_m', 'base to plan'),
                                              ('estimate_error_m', 'estimate error')]),
    'end-effector deviation [mm]': ('plots/ee_deviation', [('deviation_mm', 'distance'),
                                                           ('dx_mm', 'x'), ('dy_mm', 'y'),
                                                           ('dz_mm', 'z')]),
    'replanning [Hz]': ('plots/replanning', [('path_rate_hz', 'planned paths'),
                                             ('planner_rate_hz', 'planner (diagnostics)')]),
}
#: channel -> how the 3D panel draws it (pose: an arrow, line: poses as a line, arrows:
#: poses as arrows, scene: SceneUpdate) and its colour
SCENE = {
    'ground_truth/pose': ('pose', '#ffffff'), 'base_estimate/pose': ('pose', '#3399ff'),
    'planned_path': ('line', '#3399ff'), 'planned_ee_path': ('line', '#ff8c00'),
    'goal': ('arrows', '#1acc33'), 'plan_markers': ('scene', ''),
    'goal_markers': ('scene', ''), 'robot': ('scene', ''),
}


def _topic_settings(fl, kind: str, color: str):
    if kind == 'pose':
        return fl.BaseRendererPoseTopicSettings(visible=True, type='arrow', color=color)
    if kind in ('line', 'arrows'):
        return fl.BaseRendererPosesTopicSettings(
            visible=True, type='line' if kind == 'line' else 'arrow', line_width=0.02,
            gradient=(color, color))
    return fl.BaseRendererSceneUpdateTopicSettings(visible=True)


def layout(prefix: str = '', frame_id: str = 'map'):
    """The ``foxglove.layouts.Layout`` for the channels under ``prefix`` (the namespace)."""
    require_foxglove()
    import foxglove.layouts as fl      # optional dependency, large: imported when used
    scene = fl.ThreeDeePanel(title='robot', config=fl.ThreeDeeConfig(
        fixed_frame=frame_id, follow_tf=frame_id, follow_mode='follow-none',
        topics={f'{prefix}/{name}': _topic_settings(fl, kind, color)
                for name, (kind, color) in SCENE.items()}))
    plots = [fl.SplitItem(content=fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f'{prefix}/{channel}.{key}', label=label,
                             timestamp_method='receiveTime') for key, label in series],
        show_legend=True)))
        for title, (channel, series) in PLOTS.items()]
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=2, content=scene),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction='column',
                                                             items=plots))]))


def write_layout(path: Path, prefix: str = '', frame_id: str = 'map') -> Path:
    """Write the layout JSON to ``path``; returns it."""
    path = Path(path)
    path.write_text(layout(prefix, frame_id).to_json())
    return path
