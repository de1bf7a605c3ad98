#include "sprintblur/neighbor_index.hpp"

namespace sprintblur {

NeighborIndex::NeighborIndex(CloudView cloud, std::size_t leaf_size)
    : cloud_(cloud), adaptor_{cloud} {
  if (cloud_.size == 0) return;  // queries on an empty index find nothing
  tree_ = std::make_unique<Tree>(3, adaptor_, nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size));
  tree_->buildIndex();
}

NeighborIndex::~NeighborIndex() = default;

std::size_t NeighborIndex::knn(const double* q, std::size_t k, std::size_t* indices,
                               double* sq_dists) const {
  if (!tree_ || k == 0) return 0;
  nanoflann::KNNResultSet<double, std::size_t, std::size_t> result(k);
  result.init(indices, sq_dists);
  tree_->findNeighbors(result, q, nanoflann::SearchParams());
  return result.size();
}

void NeighborIndex::radius(const double* q, double r,
                           std::vector<std::pair<std::size_t, double>>& out) const {
  out.clear();
  if (!tree_) return;
  nanoflann::SearchParams params;
  params.sorted = false;
  tree_->radiusSearch(q, r * r, out, params);
}

}  // namespace sprintblur
