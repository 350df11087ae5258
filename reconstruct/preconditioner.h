// Preconditioners of the conjugate gradient, as objects of their own.
//
// A preconditioner approximates the inverse of the normal matrix
// N = A^T diag(w2) A of one channel's LeastSquaresSystem. It is set up once
// per system (Compute: the diagonal, the DCT eigenvalues, the multigrid
// hierarchy) and applied once per CG iteration (Apply: z = M^{-1} r). Every
// application is symmetric positive definite and independent of the thread
// count, as CG and determinism need.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "io/status.h"
#include "reconstruct/poisson_operator.h"

namespace tgpt {

/// The preconditioner M of the conjugate gradient.
enum class PreconditionerType {
  kNone,       // M = I
  kJacobi,     // M = diag(N)
  kDct,        // M = the uniform-weight N with each block's mean weight, solved exactly by DCT
  kMultigrid,  // M^{-1} = one V(2,2) cycle of Galerkin aggregation multigrid
               // (reconstruct/multigrid.h)
};

/// "none", "jacobi", "dct" or "multigrid".
const char* PreconditionerName(PreconditionerType type);
/// Parses a name PreconditionerName() prints.
bool ParsePreconditioner(const std::string& name, PreconditionerType* type);
/// Every type, in declaration order (for help texts, tests and benchmarks).
std::vector<PreconditionerType> AllPreconditioners();

/// z = M^{-1} r for one channel's normal matrix.
class Preconditioner {
 public:
  /// A new, not yet computed preconditioner of `type`.
  static std::unique_ptr<Preconditioner> Create(PreconditionerType type);
  virtual ~Preconditioner() = default;

  virtual PreconditionerType type() const = 0;
  /// Sets up for `system` on `op`; buffers are reused when called again (IRLS).
  virtual Status Compute(const PoissonOperator& op, SystemView system) = 0;
  /// z = M^{-1} r; r and z hold op.unknowns() values and do not alias.
  virtual void Apply(const float* r, float* z) = 0;
  /// For a diagonal M, the diagonal of M^{-1} (CG fuses it into its vector
  /// updates instead of calling Apply); nullptr otherwise.
  virtual const float* inverse_diagonal() const { return nullptr; }
};

}  // namespace tgpt
