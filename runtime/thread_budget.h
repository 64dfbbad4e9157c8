#pragma once
// The thread budget: how many worker threads gmmx's parallel regions may use.
//
// The paper's system runs on a four-core embedded PC next to the flight stack, so gmmx never takes
// the whole machine by default: the budget is min(4, hardware threads) unless the user sets it
// (--threads N or GMMX_THREADS). Every TBB region runs inside the budget's arena and every OpenMP
// region passes num_threads(budget.threads()), so the budget is honoured whatever the library.

#include <memory>
#include <utility>

#include <tbb/task_arena.h>
#include <tbb/task_group.h>

namespace gmmx::rt {

class ThreadBudget {
 public:
  /// threads <= 0 selects default_threads().
  explicit ThreadBudget(int threads = 0);

  /// min(4, std::thread::hardware_concurrency()), at least 1.
  static int default_threads();

  int threads() const { return threads_; }

  /// Runs f inside a TBB arena limited to threads(); nested tbb::parallel_for calls inherit it.
  template <class F>
  decltype(auto) run(F&& f) const {
    return arena_->execute(std::forward<F>(f));
  }

  /// Runs `side` as one task in the arena while the calling thread runs `main` there (with one
  /// thread, side runs after main); returns when both are done. An exception from main is rethrown
  /// once side has finished (side's own is then dropped); otherwise side's exception, if any.
  template <class Side, class Main>
  void run_beside(Side&& side, Main&& main) const {
    run([&] {
      tbb::task_group tasks;
      tasks.run([&] { side(); });
      try {
        tbb::this_task_arena::isolate([&] { main(); });
      } catch (...) {
        try {
          tasks.wait();
        } catch (...) {
        }
        throw;
      }
      tasks.wait();
    });
  }

 private:
  int threads_;
  std::unique_ptr<tbb::task_arena> arena_;
};

}  // namespace gmmx::rt
