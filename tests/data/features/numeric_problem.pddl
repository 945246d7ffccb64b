(define (problem tanks-1) (:domain tanks) (:init (= (level) 0)) (:goal (>= (level) 3)))
