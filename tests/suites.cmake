hilstand_test_suite(model_tests DIR model DEPS hilstand_model)
hilstand_test_suite(runner_tests DIR runner DEPS hilstand_runner)
