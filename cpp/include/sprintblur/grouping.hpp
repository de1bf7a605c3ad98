#pragma once
// Grouping kernels for PointNet++ (farthest-point sampling, ball query).
namespace sprintblur {}
