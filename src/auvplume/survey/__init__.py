"""Grouping and ordering of plume detections into survey waypoints (pSurveyPlanner's core)."""
from auvplume.survey.planner import (
    CLUSTER_FIELDS,
    CONFIRMED_FIELDS,
    Detection,
    format_coordinate,
    format_polygon,
    PeerClaims,
    greedy_order,
    group_centres,
    group_detections,
    near_any,
    parse_cluster_list,
    plan_survey,
    preload_grouping,
)

__all__ = [
    "CLUSTER_FIELDS",
    "CONFIRMED_FIELDS",
    "Detection",
    "PeerClaims",
    "format_coordinate",
    "format_polygon",
    "greedy_order",
    "group_centres",
    "group_detections",
    "near_any",
    "parse_cluster_list",
    "plan_survey",
    "preload_grouping",
]
