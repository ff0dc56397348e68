// The ids of stored samples and the result type of nearest-neighbour queries. Plain values.
#ifndef DYNAMEM_CORE_MEMORY_NEIGHBOR_H_
#define DYNAMEM_CORE_MEMORY_NEIGHBOR_H_

#include <cstdint>

namespace dynamem {

// A sample's stable id: its insertion sequence number, starting at 0. Ids only grow; an id is
// never reused, so the oldest live sample is the one with the smallest id.
using SampleId = uint64_t;

// One result of a K-nearest-neighbour query.
struct Neighbor {
  SampleId id;
  double distance;       // under the memory's metric
  const double* input;   // input_dim values, valid until the next mutation of the memory
  const double* output;  // output_dim values, valid until the next mutation of the memory
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_NEIGHBOR_H_
