#include "sprintblur/pcl_reference.hpp"

#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/point_types.h>

namespace sprintblur {

std::vector<std::uint8_t> pcl_statistical_outlier_mask(CloudView cloud, int k, double std_ratio) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr pc(new pcl::PointCloud<pcl::PointXYZ>);
  pc->resize(cloud.size);
  for (std::size_t i = 0; i < cloud.size; ++i) {
    (*pc)[i].x = static_cast<float>(cloud.coord(i, 0));
    (*pc)[i].y = static_cast<float>(cloud.coord(i, 1));
    (*pc)[i].z = static_cast<float>(cloud.coord(i, 2));
  }
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(pc);
  sor.setMeanK(k);
  sor.setStddevMulThresh(std_ratio);
  pcl::Indices kept;
  sor.filter(kept);
  std::vector<std::uint8_t> mask(cloud.size, 0);
  for (auto i : kept) mask[static_cast<std::size_t>(i)] = 1;
  return mask;
}

}  // namespace sprintblur
