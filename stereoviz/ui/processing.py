"""The engine as the viewer runs it: parameters from a layout, the pipeline per recording.

A layout's ``costmap`` section maps onto :class:`stereoviz.engine.EngineParams`: the inflation
radius and cost scaling factor onto the inflation layer (nav2 ``InflationLayer``), the obstacle
height band onto both obstacle sources (nav2 ``ObstacleLayer`` ``min_obstacle_height`` /
``max_obstacle_height``). Everything else keeps the engine's defaults.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from stereoviz.ui.layout import CostmapConfig, Layout


def inflation_params(costmap: CostmapConfig) -> Any:
    """The engine's default ``InflationParams`` with the layout's radius and scaling."""
    from stereoviz.engine import EngineParams

    return EngineParams().inflation.with_(
        inflation_radius=costmap.inflation_radius,
        cost_scaling_factor=costmap.cost_scaling_factor,
    )


def with_height_band(params: Any, costmap: CostmapConfig) -> Any:
    """``params`` (EngineParams) with the layout's obstacle height band on both sources."""
    band = {
        "min_obstacle_height": costmap.min_obstacle_height,
        "max_obstacle_height": costmap.max_obstacle_height,
    }
    return params.with_(lidar=replace(params.lidar, **band), stereo=replace(params.stereo, **band))


def engine_params(layout: Layout) -> Any:
    """``EngineParams`` for a layout's costmap section."""
    from stereoviz.engine import EngineParams

    params = EngineParams().with_(inflation=inflation_params(layout.costmap))
    return with_height_band(params, layout.costmap)


def default_pipeline_factory(
    layout: Layout,
    *,
    detector_model: str | None = None,
    models_dir: str | None = None,
    method: str = "xgboost",
    detector_mode: str = "auto",
    detector_imgsz: int | tuple[int, int] | None = None,
) -> Any:
    """``rec -> (processor, timeline)`` with the shipped detector and estimator (or the given
    ``detector_model`` / ``models_dir``, ``method``, ``detector_mode``, ``detector_imgsz``, as
    in ``process``); None when the engine cannot be imported (the viewer then shows raw data
    only). A missing model surfaces as the worker's error (shown in the panel), not here."""
    try:
        from stereoviz.process import build_processor
    except ImportError:
        return None
    params = engine_params(layout)

    def build(rec: Any) -> tuple[Any, Any]:
        # No timeline history: the viewer keeps each step's obstacle layers itself (compressed),
        # so a long recording does not also keep every perception and a raw snapshot per 10.
        return build_processor(
            rec,
            params=params,
            history=False,
            detector_model=detector_model,
            models_dir=models_dir,
            method=method,
            detector_mode=detector_mode,
            detector_imgsz=detector_imgsz,
        )

    return build
