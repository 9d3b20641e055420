hilstand_test_suite(model_tests DIR model DEPS hilstand_model)
