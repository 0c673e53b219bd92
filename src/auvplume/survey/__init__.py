"""Grouping and ordering of plume detections into survey waypoints (pSurveyPlanner's core)."""
from auvplume.survey.planner import (
    Detection,
    format_coordinate,
    format_polygon,
    greedy_order,
    group_centres,
    group_detections,
    parse_cluster_list,
    plan_survey,
)

__all__ = [
    "Detection",
    "format_coordinate",
    "format_polygon",
    "greedy_order",
    "group_centres",
    "group_detections",
    "parse_cluster_list",
    "plan_survey",
]
