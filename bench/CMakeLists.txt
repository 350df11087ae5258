# Google Benchmark programs (make bench); not part of ctest.
add_executable(solver_bench ${PROJECT_SOURCE_DIR}/bench/solver_bench.cpp)
target_link_libraries(solver_bench PRIVATE tgpt_reconstruct benchmark::benchmark)
add_executable(irls_sweep ${PROJECT_SOURCE_DIR}/bench/irls_sweep.cpp)
target_link_libraries(irls_sweep PRIVATE tgpt_reconstruct)
add_executable(make_synthetic ${PROJECT_SOURCE_DIR}/bench/make_synthetic.cpp)
target_link_libraries(make_synthetic PRIVATE tgpt_io)
add_executable(stability_sweep ${PROJECT_SOURCE_DIR}/bench/stability_sweep.cpp)
target_link_libraries(stability_sweep PRIVATE tgpt_reconstruct)
