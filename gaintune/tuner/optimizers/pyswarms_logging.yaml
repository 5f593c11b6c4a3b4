# Given to pyswarms through LOG_CFG: without it, every pyswarms Reporter reconfigures the
# root logger and writes report.log into the working directory.
version: 1
disable_existing_loggers: false
handlers:
  null: {class: logging.NullHandler}
loggers:
  pyswarms: {level: WARNING, handlers: [null], propagate: false}
