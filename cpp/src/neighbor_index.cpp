#include "sprintblur/neighbor_index.hpp"

#include <cmath>
#include <stdexcept>

namespace sprintblur {

namespace {
const double kUnit[3] = {1.0, 1.0, 1.0};
}

NeighborIndex::NeighborIndex(CloudView cloud, std::size_t leaf_size) : NeighborIndex(cloud, kUnit, leaf_size) {}

NeighborIndex::NeighborIndex(CloudView cloud, const double scale[3], std::size_t leaf_size)
    : cloud_(cloud), adaptor_{cloud.data, cloud.size} {
  for (int a = 0; a < 3; ++a) {
    if (!(std::isfinite(scale[a]) && scale[a] > 0.0))
      throw std::invalid_argument("index scale factors must be finite and > 0");
    scale_[a] = scale[a];
    if (scale[a] != 1.0) scaled_ = true;
  }
  if (cloud_.size == 0) return;
  if (scaled_) {
    scaled_copy_.resize(3 * cloud_.size);
    for (std::size_t i = 0; i < cloud_.size; ++i)
      for (int a = 0; a < 3; ++a) scaled_copy_[3 * i + a] = cloud_.coord(i, a) * scale_[a];
    adaptor_.data = scaled_copy_.data();
  }  // queries on an empty index find nothing
  tree_ = std::make_unique<Tree>(3, adaptor_, nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size));
  tree_->buildIndex();
}

NeighborIndex::~NeighborIndex() = default;

const std::vector<std::size_t>& NeighborIndex::leaf_order() const {
  return tree_ ? SPRINTBLUR_NF_VIND(*tree_) : empty_order_;
}

void NeighborIndex::require_unscaled(const char* what) const {
  if (scaled_) throw std::logic_error(std::string(what) + " needs an index built without scaling");
}

std::size_t NeighborIndex::knn(const double* q, std::size_t k, std::size_t* indices,
                               double* sq_dists) const {
  require_unscaled("knn");
  if (!tree_ || k == 0) return 0;
  nanoflann::KNNResultSet<double, std::size_t, std::size_t> result(k);
  result.init(indices, sq_dists);
  tree_->findNeighbors(result, q, nanoflann::SearchParams());
  return result.size();
}

void NeighborIndex::radius(const double* q, double r,
                           std::vector<std::pair<std::size_t, double>>& out) const {
  require_unscaled("radius");
  out.clear();
  if (!tree_) return;
  nanoflann::SearchParams params;
  params.sorted = false;
  tree_->radiusSearch(q, r * r, out, params);
}

}  // namespace sprintblur
