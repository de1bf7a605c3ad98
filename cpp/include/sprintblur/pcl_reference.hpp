#pragma once
// PCL's own pcl::StatisticalOutlierRemoval, run on a float copy of the cloud: the independent
// reference that the project's SOR is checked and benchmarked against.
#include <cstdint>
#include <vector>

#include "sprintblur/cloud.hpp"

namespace sprintblur {

// 1 = kept by PCL (setNegative(false)), in the cloud's order.
std::vector<std::uint8_t> pcl_statistical_outlier_mask(CloudView cloud, int k, double std_ratio);

}  // namespace sprintblur
