"""The point task's 2-D view (LASA, a user's 2-D paths): the learned field, the potential's level sets, the
demonstrations and the rollouts; zoom and pan in the page (:func:`point_view`).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def point_view(s: str, pot_art: Any, met_art: Any, demos: list[np.ndarray], rollouts: list[np.ndarray],
               unit: str) -> Any:
    """Subtask ``s``'s 2-D view: the learned field's streamlines (the acceleration direction at rest,
    −M⁻¹∇Φ), the potential's level sets, the demonstrations and the rollouts ((N, 2) each), in the task
    frame (goal at the origin, the task's length unit ``unit``)."""
    import plotly.figure_factory as ff
    import plotly.graph_objects as go

    from rmpcli.learn.stored import load_metric, load_potential

    pot = load_potential(pot_art, s)
    metric = load_metric(met_art, s) if met_art is not None else None
    allp = np.concatenate(demos + [p for p in rollouts if len(p)])
    lo, hi = allp.min(0), allp.max(0)
    pad = 0.12 * (hi - lo)
    gx = np.linspace(lo[0] - pad[0], hi[0] + pad[0], 50)
    gy = np.linspace(lo[1] - pad[1], hi[1] + pad[1], 50)
    X, Y = np.meshgrid(gx, gy)
    pts = np.stack([X.ravel(), Y.ravel()], 1)
    phi, g = pot.value_and_grad(pts)
    acc = -np.linalg.solve(metric.M(pts), g[..., None])[..., 0] if metric is not None else -g
    speed = np.linalg.norm(acc, axis=1, keepdims=True)
    unit_acc = acc / np.where(speed > 0, speed, 1.0)  # the direction only: streamlines of even density
    fig = ff.create_streamline(gx, gy, unit_acc[:, 0].reshape(X.shape), unit_acc[:, 1].reshape(X.shape),
                               density=1.1, arrow_scale=0.025 * float(np.max(hi - lo)), name="learned field",
                               line={"color": "rgba(31,119,180,0.45)", "width": 1})
    fig.add_trace(go.Contour(x=gx, y=gy, z=np.asarray(phi).reshape(X.shape), name="potential Φ (level sets)",
                             contours={"coloring": "lines"}, line={"width": 1, "dash": "dot"},
                             colorscale=[[0, "rgb(148,103,189)"], [1, "rgb(148,103,189)"]],
                             showscale=False, ncontours=14, showlegend=True, hoverinfo="skip"))
    for i, p in enumerate(demos):
        fig.add_trace(go.Scatter(x=p[:, 0], y=p[:, 1], mode="lines", name="demonstrations", legendgroup="d",
                                 showlegend=i == 0, line={"color": "black", "width": 1.5}))
    for i, p in enumerate(rollouts):
        fig.add_trace(go.Scatter(x=p[:, 0], y=p[:, 1], mode="lines", name="rollouts", legendgroup="r",
                                 showlegend=i == 0, line={"color": "rgb(230,85,13)", "width": 2}))
    fig.add_trace(go.Scatter(x=[0], y=[0], mode="markers", name="goal", marker={"symbol": "star", "size": 14,
                                                                               "color": "black"}))
    fig.update_layout(xaxis_title=f"x ({unit})", yaxis_title=f"y ({unit})", yaxis_scaleanchor="x",
                      margin={"l": 50, "r": 10, "t": 30, "b": 40}, title={"text": f"{s}: field, potential, "
                                                                                  "demos and rollouts",
                                                                          "font": {"size": 13}})
    return fig
