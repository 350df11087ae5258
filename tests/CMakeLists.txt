# One GoogleTest binary per source file it tests (tests/<module>/<file>_test.cpp).
tgpt_add_test(tests/io/frame_buffers_test.cpp tgpt_io)
tgpt_add_test(tests/io/exr_io_test.cpp tgpt_io)
tgpt_add_test(tests/io/sequence_test.cpp tgpt_io)
tgpt_add_test(tests/io/validate_test.cpp tgpt_io)
tgpt_add_test(tests/io/damaged_corpus_test.cpp tgpt_io)
tgpt_add_test(tests/apps/info_command_test.cpp tgpt_io)
