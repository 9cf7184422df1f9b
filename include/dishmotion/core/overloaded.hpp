#pragma once
/// @file
/// One visitor from several lambdas, for std::visit over a variant (a command's struct, for example).

namespace dishmotion {

template <class... F>
struct Overloaded : F... {
  using F::operator()...;
};
template <class... F>
Overloaded(F...) -> Overloaded<F...>;

}  // namespace dishmotion
