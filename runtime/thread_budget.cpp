#include "runtime/thread_budget.h"

#include <algorithm>
#include <thread>

namespace gmmx::rt {

int ThreadBudget::default_threads() {
  const unsigned hw = std::thread::hardware_concurrency();
  return std::max(1, std::min(4, static_cast<int>(hw == 0 ? 1 : hw)));
}

ThreadBudget::ThreadBudget(int threads)
    : threads_(threads > 0 ? threads : default_threads()),
      arena_(std::make_unique<tbb::task_arena>(threads_, /*reserved_for_masters=*/1)) {}

}  // namespace gmmx::rt
